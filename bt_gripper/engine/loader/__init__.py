"""Tree files (TREE_FORMAT.md sections 1-3) to py_trees trees, with every error of a file in one pass.

- :mod:`.walker`: the generic walk over the registry's node kinds and skills (:mod:`..registry`);
- :mod:`.values`: ``$params``, ``$config`` and ``{key}`` references, scopes and remaps;
- :mod:`.subtrees`: subtree nodes expanded in place;
- :mod:`.files`: finding and reading tree files, their top-level keys;
- :mod:`.names`: deterministic default node names;
- :mod:`.dataflow`: every reference written before it is read;
- :mod:`.tree`: the loaded tree.
"""

from ..spec import BB_KEY_RE
from .dataflow import DiagnosticWarning
from .files import SUBTREE_KEYS, TOP_KEYS
from .tree import LoadedTree, describe_node
from .values import PARAM_NAME_RE, REF_RE
from .walker import MAX_NODE_DEPTH, MAX_NODES, MAX_TREE_NAME_CHARS, TREE_NAME_RE, TreeLoader, repo_root

__all__ = [
    "BB_KEY_RE",
    "MAX_NODES",
    "MAX_NODE_DEPTH",
    "MAX_TREE_NAME_CHARS",
    "PARAM_NAME_RE",
    "REF_RE",
    "SUBTREE_KEYS",
    "TOP_KEYS",
    "TREE_NAME_RE",
    "DiagnosticWarning",
    "LoadedTree",
    "TreeLoader",
    "describe_node",
    "repo_root",
]
