// waveform.js: the audio's waveform (the project's min/max peaks, ~50 bins per second) drawn
// for the visible span of the time axis.

export class Waveform {
  /** @param {HTMLCanvasElement} canvas  @param {import('./timeaxis.js').TimeAxis} axis */
  constructor(canvas, axis) {
    this.canvas = canvas;
    this.axis = axis;
    this.peaks = [];
    this.duration = 0;
    new ResizeObserver(() => this.draw()).observe(canvas);
  }

  /** @param {Array<[number, number]>} peaks  @param {number} duration seconds */
  setPeaks(peaks, duration) {
    this.peaks = Array.isArray(peaks) ? peaks : [];
    this.duration = duration || 0;
    this.draw();
  }

  draw() {
    const c = this.canvas;
    const dpr = window.devicePixelRatio || 1;
    const w = Math.max(1, Math.round(c.clientWidth * dpr));
    const h = Math.max(1, Math.round(c.clientHeight * dpr));
    if (c.width !== w || c.height !== h) {
      c.width = w;
      c.height = h;
    }
    const g = c.getContext('2d');
    g.fillStyle = '#14181d';
    g.fillRect(0, 0, w, h);
    const mid = h / 2;
    g.fillStyle = '#2a323d';
    g.fillRect(0, Math.round(mid), w, 1);
    const n = this.peaks.length;
    if (!n || !this.duration) return;
    const binsPerSecond = n / this.duration;
    const a = this.axis;
    const scale = (h / 2) * 0.92;
    g.fillStyle = '#4f9ad6';
    for (let px = 0; px < w; px++) {
      const t0 = a.t(px / dpr);
      const t1 = a.t((px + 1) / dpr);
      if (t1 < 0 || t0 > this.duration) continue;
      const lo = Math.max(0, Math.floor(t0 * binsPerSecond));
      let hi = Math.min(n, Math.ceil(t1 * binsPerSecond));
      if (hi <= lo) hi = Math.min(n, lo + 1);
      let min = 0;
      let max = 0;
      for (let i = lo; i < hi; i++) {
        const [a0, a1] = this.peaks[i];
        if (a0 < min) min = a0;
        if (a1 > max) max = a1;
      }
      const y0 = mid - max * scale;
      const y1 = mid - min * scale;
      g.fillRect(px, y0, 1, Math.max(1, y1 - y0));
    }
  }
}
