// A small time-series plot on a canvas: lines, an optional band, autoscaled axes, a legend.
// No dependencies; enough for the monitor's four live plots.

export class Plot {
  constructor(canvas, { lines, band = null, yLabel = "", y2 = null }) {
    this.canvas = canvas;
    this.ctx = canvas.getContext("2d");
    this.lines = lines; // [{label, color, y: index into a row, axis: 1|2}]
    this.band = band; // {center: index, rel: 0.05, color}
    this.yLabel = yLabel;
    this.y2 = y2; // {label} for a second y axis on the right
    this.rows = [];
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
    if (hi - lo < 1e-9) { lo -= 1; hi += 1; }
    const pad = (hi - lo) * 0.08;
    return [lo >= 0 && lo - pad < 0 ? 0 : lo - pad, hi + pad]; // areas and widths stay >= 0
  }

  draw() {
    const { ctx, canvas } = this;
    const W = canvas.width, H = canvas.height;
    const L = 52, R = this.y2 ? 46 : 10, T = 18, B = 22;
    ctx.clearRect(0, 0, W, H);
    ctx.font = "11px system-ui, sans-serif";
    const rows = this.rows;
    const t0 = rows.length ? rows[0][0] : 0;
    const t1 = rows.length ? Math.max(rows[rows.length - 1][0], t0 + 1) : 1;
    const [y0, y1] = this.range(1);
    const [z0, z1] = this.y2 ? this.range(2) : [0, 1];
    const X = (t) => L + ((t - t0) / (t1 - t0)) * (W - L - R);
    const Y = (v) => T + (1 - (v - y0) / (y1 - y0)) * (H - T - B);
    const Z = (v) => T + (1 - (v - z0) / (z1 - z0)) * (H - T - B);
    // grid and ticks
    ctx.strokeStyle = "#e6e9ed"; ctx.fillStyle = "#6b7480"; ctx.lineWidth = 1;
    for (let i = 0; i <= 4; i++) {
      const v = y0 + ((y1 - y0) * i) / 4, y = Y(v);
      ctx.beginPath(); ctx.moveTo(L, y); ctx.lineTo(W - R, y); ctx.stroke();
      ctx.textAlign = "right"; ctx.fillText(fmt(v), L - 4, y + 3);
      if (this.y2) { ctx.textAlign = "left"; ctx.fillText(fmt(z0 + ((z1 - z0) * i) / 4), W - R + 4, y + 3); }
    }
    ctx.textAlign = "center";
    for (let i = 0; i <= 5; i++) {
      const t = t0 + ((t1 - t0) * i) / 5;
      ctx.fillText(t.toFixed(1) + " s", X(t), H - 6);
    }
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
      ctx.fillStyle = line.color; ctx.fillRect(x, 5, 12, 3);
      ctx.fillStyle = "#1d232b"; ctx.fillText(line.label, x + 15, 10);
      x += 22 + ctx.measureText(line.label).width;
    }
    this.canvas.dataset.points = String(this.count(0));
  }
}

function fmt(v) {
  const a = Math.abs(v);
  if (a >= 1000) return v.toFixed(0);
  if (a >= 10) return v.toFixed(1);
  return v.toFixed(2);
}
