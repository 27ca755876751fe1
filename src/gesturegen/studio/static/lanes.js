// lanes.js: the score editor on the time axis: the ruler, the words row and one lane per label
// group (draw on an empty part, drag to move, drag an edge to resize, click to select), the
// per-lane default, the time cursor, zoom and scroll.

import { NONE } from './state.js';
import { valueColour } from './colours.js';
import { formatTime } from './timeaxis.js';

const EDGE_PX = 6; // grab zone of an interval's edge
const DRAW_MIN_PX = 4; // a shorter drag on a lane is a click
const EPS = 1e-6;

function el(tag, cls, attrs = {}) {
  const node = document.createElement(tag);
  if (cls) node.className = cls;
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, v);
  return node;
}

/** A lane's short title: "phase_right" -> "phase", "gesture_position_left" -> "position". */
function laneTitle(group) {
  return group.name.replace(/_(left|right)$/, '').replace(/^gesture_/, '').replace(/_/g, ' ');
}

export class ScoreEditor {
  /**
   * @param {object} opts {axis, store, info, groups (Map), onSelect(id), onSeek(t), onScrub(t, done)}
   */
  constructor(opts) {
    Object.assign(this, opts);
    this.selected = null;
    this.lastValue = new Map(); // group -> last value chosen (new intervals get it)
    this.time = 0;
    this.ruler = document.getElementById('ruler');
    this.wordsRow = document.getElementById('words');
    this.lanesBox = document.getElementById('lanes');
    this.cursor = document.getElementById('cursor');
    this.scroll = document.getElementById('time-scroll');
    this.score = document.getElementById('score');
    this.laneEls = new Map();
    this.defaultEls = new Map();
    this.drag = null;
    this.frame = 0;
    this.build();
    this.bind();
  }

  // -- layout ---------------------------------------------------------------------------
  build() {
    this.lanesBox.textContent = '';
    let previousSide;
    for (const name of this.info.lanes ?? this.info.groups.map((g) => g.name)) {
      const group = this.groups.get(name);
      if (!group) continue;
      const side = group.side ?? 'spoken';
      const row = el('div', 'lane-row', { 'data-lane-row': name });
      if (previousSide !== undefined && side !== previousSide) row.classList.add('section-start');
      previousSide = side;
      const head = el('div', 'row-head', { title: `${group.name}${group.title ? ` — ${group.title}` : ''}` });
      const label = el('span', 'lane-title');
      const tag = el('span', `side-tag ${side}`);
      tag.textContent = side === 'right' ? 'R' : side === 'left' ? 'L' : 'S';
      label.append(tag, document.createTextNode(laneTitle(group)));
      head.append(label, this.defaultControl(group));
      const lane = el('div', 'lane', { 'data-lane': name, 'data-testid': `lane-${name}` });
      row.append(head, lane);
      this.lanesBox.append(row);
      this.laneEls.set(name, lane);
    }
  }

  /** The per-group default: a select of the classes (or a number for a float group). */
  defaultControl(group) {
    let control;
    if (group.kind === 'float') {
      control = el('input', 'lane-default', {
        type: 'number', min: '0', max: '1', step: '0.1', placeholder: 'default', 'data-default': group.name,
      });
    } else {
      control = el('select', 'lane-default', { 'data-default': group.name, title: 'default value of the whole clip' });
      const opts = [['', 'default: —'], [NONE, 'nothing'], ...group.classes.map((c) => [c.name, `${c.name} · ${c.gloss}`])];
      for (const [value, text] of opts) {
        const o = el('option');
        o.value = value;
        o.textContent = text;
        control.append(o);
      }
    }
    control.addEventListener('change', () => {
      const raw = control.value;
      const value = group.kind === 'float' ? (raw === '' ? '' : Number(raw)) : raw;
      this.store.edit((m) => {
        if (value === '' || (typeof value === 'number' && !Number.isFinite(value))) delete m.defaults[group.name];
        else m.defaults[group.name] = value;
      });
    });
    control.addEventListener('mousedown', (e) => e.stopPropagation());
    this.defaultEls.set(group.name, control);
    return control;
  }

  // -- events ---------------------------------------------------------------------------
  bind() {
    this.lanesBox.addEventListener('mousedown', (e) => this.onLaneDown(e));
    this.ruler.addEventListener('mousedown', (e) => this.onSeekDown(e, this.ruler));
    document.getElementById('waveform').addEventListener('mousedown', (e) =>
      this.onSeekDown(e, document.getElementById('waveform')));
    this.wordsRow.addEventListener('click', (e) => {
      const w = e.target.closest('.word');
      if (w) this.onSeek(Number(w.dataset.start));
    });
    this.wordsRow.addEventListener('dblclick', (e) => {
      const w = e.target.closest('.word');
      if (w && this.selected) this.onBindWord?.(this.selected, Number(w.dataset.index));
    });
    this.score.addEventListener('wheel', (e) => this.onWheel(e), { passive: false });
    this.scroll.addEventListener('input', () => this.axis.scrollTo(Number(this.scroll.value)));
    window.addEventListener('mousemove', (e) => this.onMove(e));
    window.addEventListener('mouseup', (e) => this.onUp(e));
    new ResizeObserver(() => this.measure()).observe(this.lanesBox);
  }

  measure() {
    const any = this.laneEls.values().next().value ?? this.ruler;
    const width = any.clientWidth || this.ruler.clientWidth;
    if (width > 0) this.axis.setWidth(width);
  }

  /** Time (s) under a mouse event, from the left edge of `track`. */
  timeAt(e, track) {
    const rect = track.getBoundingClientRect();
    return this.axis.t(e.clientX - rect.left);
  }

  /** Client x of time t (for tests and tools). */
  clientX(t) {
    const rect = this.ruler.getBoundingClientRect();
    return rect.left + this.axis.x(t);
  }

  onSeekDown(e, track) {
    if (e.button !== 0 || !this.axis.duration) return;
    e.preventDefault();
    this.drag = { kind: 'seek', track };
    this.onSeek(this.clampTime(this.timeAt(e, track)));
  }

  onWheel(e) {
    if (!this.axis.duration) return;
    const track = this.ruler;
    if (e.ctrlKey || e.metaKey) {
      e.preventDefault();
      this.axis.zoom(e.deltaY < 0 ? 1.25 : 0.8, this.timeAt(e, track));
    } else if (e.shiftKey || Math.abs(e.deltaX) > Math.abs(e.deltaY)) {
      e.preventDefault();
      const dx = Math.abs(e.deltaX) > Math.abs(e.deltaY) ? e.deltaX : e.deltaY;
      this.axis.scrollTo(this.axis.start + dx / this.axis.pps);
    }
  }

  clampTime(t) {
    return Math.min(Math.max(0, t), this.axis.duration || 0);
  }

  /** [lo, hi]: the free room of `group` around [start, end], not crossing other intervals. */
  room(group, start, end, skipId) {
    let lo = 0;
    let hi = this.axis.duration || Infinity;
    for (const { iv, span } of this.store.lane(group)) {
      if (iv.id === skipId || !span) continue;
      const [s, e] = span;
      if (e <= start + EPS) lo = Math.max(lo, e);
      else if (s >= end - EPS) hi = Math.min(hi, s);
    }
    return [lo, hi];
  }

  onLaneDown(e) {
    if (e.button !== 0) return;
    const lane = e.target.closest('.lane');
    if (!lane) return;
    const group = lane.dataset.lane;
    const ivEl = e.target.closest('.iv');
    e.preventDefault();
    if (ivEl) {
      const iv = this.store.byId(ivEl.dataset.id);
      if (!iv) return;
      this.select(iv.id);
      if (iv.word) return; // a word-bound interval follows its word
      const edge = e.target.closest('.edge');
      const t = this.timeAt(e, lane);
      const [lo, hi] = this.room(group, iv.start, iv.end, iv.id);
      this.store.beginGesture();
      this.drag = {
        kind: edge ? (edge.classList.contains('l') ? 'start' : 'end') : 'move',
        id: iv.id, lane, t0: t, start: iv.start, end: iv.end, lo, hi, moved: false,
      };
      return;
    }
    if (!this.axis.duration) {
      this.onMessage?.('load audio first (a file or a corpus clip), then draw on the lanes');
      return;
    }
    const t = this.clampTime(this.timeAt(e, lane));
    const [lo, hi] = this.room(group, t, t);
    const ghost = el('div', 'iv drawing');
    const groupInfo = this.groups.get(group);
    ghost.style.background = valueColour(groupInfo, this.newValue(groupInfo));
    lane.append(ghost);
    this.drag = { kind: 'draw', lane, group, t0: t, t1: t, x0: e.clientX, lo, hi, ghost };
    this.placeGhost();
  }

  placeGhost() {
    const d = this.drag;
    const [a, b] = [Math.min(d.t0, d.t1), Math.max(d.t0, d.t1)];
    d.ghost.style.left = `${this.axis.x(a)}px`;
    d.ghost.style.width = `${Math.max(1, (b - a) * this.axis.pps)}px`;
  }

  onMove(e) {
    const d = this.drag;
    if (!d) return;
    if (d.kind === 'seek') {
      this.onSeek(this.clampTime(this.timeAt(e, d.track)));
      return;
    }
    const t = this.timeAt(e, d.lane);
    if (d.kind === 'draw') {
      d.t1 = Math.min(Math.max(t, d.lo), d.hi);
      this.placeGhost();
      return;
    }
    const iv = this.store.byId(d.id);
    if (!iv) return;
    const dt = t - d.t0;
    const minLen = 1 / (this.info.fps || 15);
    if (d.kind === 'move') {
      const len = d.end - d.start;
      const start = Math.min(Math.max(d.start + dt, d.lo), d.hi - len);
      iv.start = start;
      iv.end = start + len;
    } else if (d.kind === 'start') {
      iv.start = Math.min(Math.max(d.start + dt, d.lo), d.end - minLen);
    } else {
      iv.end = Math.max(Math.min(d.end + dt, d.hi), d.start + minLen);
    }
    d.moved = true;
    this.store.preview();
  }

  onUp(e) {
    const d = this.drag;
    if (!d) return;
    this.drag = null;
    if (d.kind === 'seek') return;
    if (d.kind === 'draw') {
      d.ghost.remove();
      const a = Math.min(d.t0, d.t1);
      const b = Math.max(d.t0, d.t1);
      if (Math.abs(e.clientX - d.x0) < DRAW_MIN_PX || b - a < 1e-3) {
        this.select(null); // a click on an empty part: deselect and seek there
        this.onSeek(d.t0);
        return;
      }
      const group = this.groups.get(d.group);
      const iv = {
        id: `iv${Date.now().toString(36)}${Math.random().toString(36).slice(2, 6)}`,
        group: d.group, start: a, end: b, value: this.newValue(group), word: null,
      };
      this.store.edit((m) => m.intervals.push(iv));
      this.select(iv.id);
      return;
    }
    this.store.endGesture();
  }

  /** The value a new interval of `group` gets: the last one chosen there, else the first class. */
  newValue(group) {
    if (this.lastValue.has(group.name)) return this.lastValue.get(group.name);
    return group.kind === 'float' ? 1 : group.classes[0]?.name ?? NONE;
  }

  select(id) {
    this.selected = id;
    this.render();
    this.onSelect?.(id);
  }

  // -- drawing --------------------------------------------------------------------------
  render() {
    this.renderRuler();
    this.renderWords();
    this.renderLanes();
    this.renderDefaults();
    this.renderScroll();
    this.setTime(this.time);
  }

  renderRuler() {
    const a = this.axis;
    this.ruler.textContent = '';
    if (!a.duration) return;
    const step = a.tickStep();
    const minor = step / 5;
    const first = Math.floor(a.start / minor) * minor;
    for (let t = first; t <= a.end + minor; t += minor) {
      if (t < -EPS || t > a.duration + EPS) continue;
      const major = Math.abs(t / step - Math.round(t / step)) < 1e-6;
      const tick = el('div', major ? 'tick' : 'tick minor');
      tick.style.left = `${a.x(t)}px`;
      if (major) tick.textContent = formatTime(t, step < 1 ? 2 : 0);
      this.ruler.append(tick);
    }
  }

  renderWords() {
    const a = this.axis;
    this.wordsRow.textContent = '';
    this.store.words.forEach(([s, e, w], i) => {
      if (e < a.start || s > a.end) return;
      const chip = el('div', 'word', {
        'data-index': String(i), 'data-start': String(s), title: `${w}  ${s.toFixed(2)}–${e.toFixed(2)} s`,
        'data-testid': 'word',
      });
      chip.style.left = `${a.x(s)}px`;
      chip.style.width = `${Math.max(2, (e - s) * a.pps - 1)}px`;
      chip.textContent = w;
      this.wordsRow.append(chip);
    });
  }

  renderLanes() {
    const a = this.axis;
    for (const [group, lane] of this.laneEls) {
      for (const old of lane.querySelectorAll('.iv:not(.drawing)')) old.remove();
      const info = this.groups.get(group);
      lane.classList.toggle('has-default', group in this.store.model.defaults);
      this.store.lane(group).forEach(({ iv, span }, index) => {
        if (!span) return;
        const [s, e] = span;
        if ((e < a.start || s > a.end) && iv.id !== this.selected) return;
        const node = el('div', 'iv', {
          'data-interval': `${group}:${index}`, 'data-group': group, 'data-index': String(index),
          'data-id': iv.id, 'data-value': String(iv.value), 'data-testid': 'interval',
        });
        if (iv.word) node.classList.add('word-bound');
        if (iv.id === this.selected) node.classList.add('selected');
        node.style.left = `${a.x(s)}px`;
        node.style.width = `${Math.max(3, (e - s) * a.pps)}px`;
        node.style.background = valueColour(info, iv.value);
        const text = iv.value === NONE ? 'nothing' : String(iv.value);
        node.textContent = iv.word ? `${text} · “${iv.word.word}”` : text;
        node.title = `${group} = ${text}  ${s.toFixed(2)}–${e.toFixed(2)} s${iv.word ? `  (bound to “${iv.word.word}” #${iv.word.occurrence})` : ''}`;
        if (!iv.word) {
          node.append(el('span', 'edge l'), el('span', 'edge r'));
        }
        lane.append(node);
      });
    }
  }

  renderDefaults() {
    for (const [group, control] of this.defaultEls) {
      const value = this.store.model.defaults[group];
      const text = value === undefined ? '' : String(value);
      if (control.value !== text && document.activeElement !== control) {
        if (control.tagName === 'SELECT' && text && ![...control.options].some((o) => o.value === text)) {
          const o = el('option');
          o.value = text;
          o.textContent = text;
          control.append(o);
        }
        control.value = text;
      }
      control.classList.toggle('set', value !== undefined);
    }
  }

  renderScroll() {
    const a = this.axis;
    const max = Math.max(0, a.duration - a.span);
    this.scroll.max = String(max);
    this.scroll.value = String(a.start);
    this.scroll.disabled = max <= 0;
    this.scroll.style.visibility = max > 0 ? 'visible' : 'hidden';
  }

  /** Move the time cursor to t seconds. */
  setTime(t) {
    this.time = t;
    const a = this.axis;
    const x = a.x(t);
    const visible = a.duration > 0 && x >= 0 && x <= a.width;
    this.cursor.hidden = !visible;
    if (visible) {
      const head = this.ruler.getBoundingClientRect().left - this.score.getBoundingClientRect().left;
      this.cursor.style.left = `${head + x}px`;
    }
  }
}
