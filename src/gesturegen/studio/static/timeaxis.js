// timeaxis.js: the one time axis shared by the ruler, waveform, words and lanes: which span of
// the audio is visible (start, pixels per second), zoom and scroll, time <-> x conversion.

const MIN_PPS = 4;
const MAX_PPS = 2000;

export class TimeAxis {
  constructor() {
    this.start = 0; // seconds at the left edge of the tracks
    this.pps = 80; // pixels per second
    this.width = 600; // track width in px
    this.duration = 0; // seconds of audio (0: none)
    this.listeners = new Set();
  }

  /** Call fn() whenever the visible span changes. */
  onChange(fn) {
    this.listeners.add(fn);
  }

  emit() {
    for (const fn of this.listeners) fn();
  }

  /** Visible seconds. */
  get span() {
    return this.width / this.pps;
  }

  get end() {
    return this.start + this.span;
  }

  /** x in px from the track's left edge for time t (s). */
  x(t) {
    return (t - this.start) * this.pps;
  }

  /** Time (s) at x px from the track's left edge. */
  t(x) {
    return this.start + x / this.pps;
  }

  setWidth(width) {
    const w = Math.max(50, Math.round(width));
    if (w === this.width) return;
    const fit = this.isFit();
    this.width = w;
    if (fit) this.fit(false);
    this.clamp();
    this.emit();
  }

  setDuration(seconds) {
    this.duration = Math.max(0, Number(seconds) || 0);
    this.fit();
  }

  isFit() {
    return this.duration > 0 && Math.abs(this.pps - this.fitPps()) < 1e-6 && this.start === 0;
  }

  fitPps() {
    return this.duration > 0 ? Math.min(MAX_PPS, Math.max(MIN_PPS, this.width / this.duration)) : 80;
  }

  /** Show the whole audio. */
  fit(emit = true) {
    this.pps = this.fitPps();
    this.start = 0;
    if (emit) this.emit();
  }

  /** Zoom by factor around time `at` (default: the middle of the view). */
  zoom(factor, at = this.start + this.span / 2) {
    const pps = Math.min(MAX_PPS, Math.max(Math.min(MIN_PPS, this.fitPps()), this.pps * factor));
    const frac = (at - this.start) / this.span;
    this.pps = pps;
    this.start = at - frac * this.span;
    this.clamp();
    this.emit();
  }

  /** Scroll so that the view starts at t. */
  scrollTo(t) {
    this.start = t;
    this.clamp();
    this.emit();
  }

  /** Scroll (a page at a time) so that t is visible. */
  reveal(t) {
    if (t >= this.start && t <= this.end) return;
    this.scrollTo(t - this.span * 0.1);
  }

  clamp() {
    const maxStart = Math.max(0, this.duration - this.span);
    this.start = Math.min(Math.max(0, this.start), maxStart);
  }

  /** Tick step (s) so that labels are about 80 px apart. */
  tickStep() {
    const steps = [0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1, 2, 5, 10, 15, 30, 60, 120, 300, 600];
    return steps.find((s) => s * this.pps >= 80) ?? 600;
  }
}

/** m:ss.cc for a time in seconds. */
export function formatTime(t, digits = 2) {
  const s = Math.max(0, t);
  const m = Math.floor(s / 60);
  const rest = (s - m * 60).toFixed(digits).padStart(digits ? digits + 3 : 2, '0');
  return `${m}:${rest}`;
}
