"""Trials on the real cell with the operator in the loop (``backend: real``).

Trials run one after the other on the wall clock. Before each one the operator is asked to
reset the scene with the named object; after it, to confirm the outcome: was the object held
through the rub, and is the classifier's label right. The operator's answers are recorded
with the trial (``operator`` in ``trials.jsonl``) and the held answer is the one that counts:
on hardware a person sees a drop that the tactile signal may miss. Enter accepts what the run
itself concluded. ``q``, end of input or Ctrl-C at a prompt ends the series; ``s`` skips a
trial (it is recorded as skipped and not counted).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from .plan import TrialSpec
from .pool import OnResult, SeriesOutcome
from .trial import TrialResult, run_trial

Ask = Callable[[str], str]
Say = Callable[[str], None]


class _StopSeries(Exception):  # noqa: N818 (a signal, not an error)
    """The operator ended the series."""


def _ask(ask: Ask, prompt: str) -> str:
    try:
        return ask(prompt).strip().lower()
    except (EOFError, KeyboardInterrupt):
        raise _StopSeries from None


def _choice(ask: Ask, say: Say, prompt: str, choices: dict[str, str]) -> str:
    while True:
        answer = _ask(ask, prompt)
        if answer in choices:
            return choices[answer]
        say(f"  please answer one of: {', '.join(repr(k) if k else 'Enter' for k in choices)}")


def _yes_no(ask: Ask, say: Say, question: str, default: bool) -> bool:
    hint = "[Y/n]" if default else "[y/N]"
    choices = {"": "yes" if default else "no", "y": "yes", "yes": "yes", "n": "no", "no": "no", "q": "quit"}
    answer = _choice(ask, say, f"{question} {hint} > ", choices)
    if answer == "quit":
        raise _StopSeries
    return answer == "yes"


def _skipped(spec: TrialSpec) -> TrialResult:
    return TrialResult(
        tree=spec.tree_name,
        object=spec.object_name,
        index=spec.index,
        seed=spec.seed,
        outcome="skipped",
        held=False,
        reason="skipped by the operator",
        operator={"skipped": True},
    )


def run_with_operator(
    specs: Sequence[TrialSpec],
    *,
    ask: Ask | None = None,
    say: Say | None = None,
    on_result: OnResult | None = None,
) -> SeriesOutcome:
    """Run ``specs`` one by one, asking the operator before and after each (module docstring).

    ``ask``/``say``: how to prompt and tell the operator (default: ``input`` and ``print``).
    """
    ask = ask or (lambda prompt: input(prompt))
    say = say or print
    results: list[TrialResult] = []
    try:
        for k, spec in enumerate(specs, 1):
            say(f"\n[{k}/{len(specs)}] {spec.tree_name}, object '{spec.object_name}', trial {spec.index + 1}")
            step = _choice(
                ask,
                say,
                f"  reset the scene: bury '{spec.object_name}' at the marked spot in the bin, gripper clear. "
                "Enter = run, s = skip, q = stop > ",
                {"": "run", "s": "skip", "q": "quit"},
            )
            if step == "quit":
                raise _StopSeries
            if step == "skip":
                result = _skipped(spec)
            else:
                result = run_trial(spec)
                if result.outcome == "interrupted":
                    say("  interrupted: the robot was stopped")
                    return SeriesOutcome(results, True)
                try:
                    _confirm(result, ask, say)
                except _StopSeries:  # the trial ran: keep it, judged by the run alone
                    results.append(result)
                    if on_result is not None:
                        on_result(spec, result)
                    raise
            results.append(result)
            if on_result is not None:
                on_result(spec, result)
    except _StopSeries:
        say("  series stopped by the operator")
        return SeriesOutcome(results, True)
    return SeriesOutcome(results, False)


def _confirm(result: TrialResult, ask: Ask, say: Say) -> None:
    """Ask the operator about the outcome and record the answers on ``result``."""
    said = f"  run: {result.outcome}"
    if result.reason:
        said += f" ({result.reason})"
    if result.label is not None:
        conf = f" {result.confidence:.2f}" if result.confidence is not None else ""
        said += f"; label '{result.label}'{conf}"
    say(said)
    auto_held = result.held
    try:
        held = _yes_no(ask, say, f"  did the gripper hold '{result.object}' through the rub?", auto_held)
        label_correct = None
        if held and result.label is not None:
            label_correct = _yes_no(
                ask, say, f"  is the label '{result.label}' correct?", result.label == result.object
            )
    except _StopSeries:
        result.operator = {"held": None, "auto_held": auto_held, "label_correct": None, "answered": False}
        raise
    result.operator = {"held": held, "auto_held": auto_held, "label_correct": label_correct, "answered": True}
    result.held = held
