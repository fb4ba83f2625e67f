// A small time-series plot on a canvas: lines, an optional band, autoscaled axes with round
// ticks, a legend. No dependencies; enough for the monitor's live plots.

// Round ticks (1, 2 or 5 times a power of ten) in [lo, hi], about `count` intervals of them:
// {step, ticks, label(v)}; a label has the decimals it needs ("0", "0.5", never "0.00").
export function niceTicks(lo, hi, count) {
  if (!(hi > lo)) hi = lo + 1;
  const raw = (hi - lo) / Math.max(1, count);
  const mag = Math.pow(10, Math.floor(Math.log10(raw)));
  const step = [1, 2, 5, 10].map((m) => m * mag).find((s) => s >= raw * (1 - 1e-9));
  const decimals = Math.max(0, -Math.floor(Math.log10(step) + 1e-9));
  const ticks = [];
  for (let k = Math.ceil(lo / step - 1e-9); k <= Math.floor(hi / step + 1e-9); k++) ticks.push(k * step);
  const label = (v) => {
    const text = v.toFixed(decimals).replace(/(\.\d*?)0+$/, "$1").replace(/\.$/, "");
    return text === "-0" ? "0" : text;
  };
  return { step, ticks, label };
}

// An axis over [lo, hi] widened to whole steps of round ticks: it starts and ends on a tick.
function niceAxis(lo, hi, count) {
  const { step, label } = niceTicks(lo, hi, count);
  let a = Math.floor(lo / step + 1e-9), b = Math.ceil(hi / step - 1e-9);
  if (b <= a) { a -= 1; b += 1; }
  const ticks = [];
  for (let k = a; k <= b; k++) ticks.push(k * step);
  return { lo: a * step, hi: b * step, step, ticks, label };
}

const FONT = "11px system-ui, sans-serif";
const Y_TICKS = 4;
const X_TICK_PX = 80; // about one time label per 80 px

export class Plot {
  constructor(canvas, { lines, band = null, yLabel = "", y2 = null }) {
    this.canvas = canvas;
    this.ctx = canvas.getContext("2d");
    this.lines = lines; // [{label, color, y: index into a row, axis: 1|2}]
    this.band = band; // {center: index, rel: 0.05, color}
    this.yLabel = yLabel;
    this.y2 = y2; // {label} for a second y axis on the right
    this.rows = [];
    this.labelBoxes = []; // [x0, x1] of every tick label drawn (the browser test checks they fit)
  }

  setRows(rows) { this.rows = rows; }

  // How many values of line i are drawn (the browser test reads this).
  count(i = 0) {
    const k = this.lines[i].y;
    let n = 0;
    for (const r of this.rows) if (r[k] !== null && r[k] !== undefined) n++;
    return n;
  }

  range(axis) {
    let lo = Infinity, hi = -Infinity;
    for (const line of this.lines) {
      if ((line.axis || 1) !== axis) continue;
      for (const r of this.rows) {
        const v = r[line.y];
        if (v === null || v === undefined) continue;
        if (v < lo) lo = v;
        if (v > hi) hi = v;
      }
    }
    if (this.band && axis === 1) {
      for (const r of this.rows) {
        const c = r[this.band.center];
        if (c === null || c === undefined) continue;
        lo = Math.min(lo, c * (1 - this.band.rel));
        hi = Math.max(hi, c * (1 + this.band.rel));
      }
    }
    if (!isFinite(lo)) return [0, 1];
    if (hi - lo < 1e-9) return [lo - 1, hi + 1]; // a constant: one unit either side
    const pad = (hi - lo) * 0.03; // a line at the extreme stays off the frame
    return [lo >= 0 && lo - pad < 0 ? 0 : lo - pad, hi + pad]; // areas and widths stay >= 0
  }

  draw() {
    const { ctx, canvas } = this;
    const W = canvas.width, H = canvas.height;
    ctx.clearRect(0, 0, W, H);
    ctx.font = FONT;
    const rows = this.rows;
    const yt = niceAxis(...this.range(1), Y_TICKS);
    const zt = this.y2 ? niceAxis(...this.range(2), Y_TICKS) : null;
    const [y0, y1] = [yt.lo, yt.hi];
    const [z0, z1] = zt ? [zt.lo, zt.hi] : [0, 1];
    const widest = (t) => Math.max(...t.ticks.map((v) => ctx.measureText(t.label(v)).width));
    const t0 = rows.length ? rows[0][0] : 0;
    const t1 = rows.length ? Math.max(rows[rows.length - 1][0], t0 + 1) : 1;
    const xt = niceTicks(t0, t1, Math.max(2, Math.floor((W - 100) / X_TICK_PX)));
    const xText = (t) => xt.label(t) + " s";
    const xWidest = Math.max(...xt.ticks.map((t) => ctx.measureText(xText(t)).width));
    // margins fit the labels: y tick labels and the rotated axis titles; half a time label,
    // centred under the last tick, on the right
    const L = Math.ceil(widest(yt)) + 22, T = 20, B = 22;
    const R = Math.max(zt ? Math.ceil(widest(zt)) + 22 : 0, Math.ceil(xWidest / 2) + 2);
    const X = (t) => L + ((t - t0) / (t1 - t0)) * (W - L - R);
    const Y = (v) => T + (1 - (v - y0) / (y1 - y0)) * (H - T - B);
    const Z = (v) => T + (1 - (v - z0) / (z1 - z0)) * (H - T - B);
    this.labelBoxes = [];
    const label = (text, x, y, align) => {
      const w = ctx.measureText(text).width;
      const x0 = align === "right" ? x - w : align === "left" ? x : x - w / 2;
      ctx.textAlign = "left";
      ctx.fillText(text, x0, y);
      this.labelBoxes.push([x0, x0 + w]);
    };
    // grid and ticks
    ctx.strokeStyle = "#e6e9ed"; ctx.fillStyle = "#6b7480"; ctx.lineWidth = 1;
    for (const v of yt.ticks) {
      const y = Math.round(Y(v)) + 0.5;
      ctx.beginPath(); ctx.moveTo(L, y); ctx.lineTo(W - R, y); ctx.stroke();
      label(yt.label(v), L - 4, y + 3, "right");
    }
    if (zt) {
      for (const v of zt.ticks) {
        const y = Math.round(Z(v)) + 0.5;
        ctx.beginPath(); ctx.moveTo(W - R, y); ctx.lineTo(W - R + 3, y); ctx.stroke();
        label(zt.label(v), W - R + 5, y + 3, "left");
      }
    }
    for (const t of xt.ticks) {
      const x = Math.round(X(t)) + 0.5;
      ctx.beginPath(); ctx.moveTo(x, H - B); ctx.lineTo(x, H - B + 3); ctx.stroke();
      label(xText(t), x, H - 6, "center");
    }
    ctx.textAlign = "center";
    ctx.save(); ctx.translate(11, (T + H - B) / 2); ctx.rotate(-Math.PI / 2);
    ctx.fillText(this.yLabel, 0, 0); ctx.restore();
    if (this.y2) {
      ctx.save(); ctx.translate(W - 8, (T + H - B) / 2); ctx.rotate(Math.PI / 2);
      ctx.fillText(this.y2.label, 0, 0); ctx.restore();
    }
    // band (e.g. c_desired +-5 %), drawn where its centre is known
    if (this.band) {
      const k = this.band.center, rel = this.band.rel;
      ctx.fillStyle = this.band.color;
      let seg = [];
      const flush = () => {
        if (seg.length > 1) {
          ctx.beginPath();
          seg.forEach(([t, c], i) => (i ? ctx.lineTo(X(t), Y(c * (1 + rel))) : ctx.moveTo(X(t), Y(c * (1 + rel)))));
          for (let i = seg.length - 1; i >= 0; i--) ctx.lineTo(X(seg[i][0]), Y(seg[i][1] * (1 - rel)));
          ctx.closePath(); ctx.fill();
        }
        seg = [];
      };
      for (const r of rows) (r[k] === null ? flush() : seg.push([r[0], r[k]]));
      flush();
    }
    // lines (gaps where a value is null)
    for (const line of this.lines) {
      const S = (line.axis || 1) === 2 ? Z : Y;
      ctx.strokeStyle = line.color; ctx.lineWidth = line.width || 1.5;
      ctx.setLineDash(line.dash || []);
      ctx.beginPath();
      let pen = false;
      for (const r of rows) {
        const v = r[line.y];
        if (v === null || v === undefined) { pen = false; continue; }
        const x = X(r[0]), y = S(v);
        if (pen) ctx.lineTo(x, y); else ctx.moveTo(x, y);
        pen = true;
      }
      ctx.stroke();
    }
    ctx.setLineDash([]);
    // legend
    let x = L + 4;
    ctx.textAlign = "left";
    for (const line of this.lines) {
      ctx.fillStyle = line.color; ctx.fillRect(x, 6, 12, 3);
      ctx.fillStyle = "#1d232b"; ctx.fillText(line.label, x + 15, 11);
      x += 22 + ctx.measureText(line.label).width;
    }
    const d = canvas.dataset;
    d.points = String(this.count(0));
    d.yticks = yt.ticks.map(yt.label).join(",");
    d.xticks = xt.ticks.map(xt.label).join(",");
    if (zt) d.y2ticks = zt.ticks.map(zt.label).join(",");
  }
}
