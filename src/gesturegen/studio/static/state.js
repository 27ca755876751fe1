// state.js: the score being edited (one interval per group, word bindings, defaults), its
// conversion to and from the timeline JSON of `generate --labels`, the undo/redo stack and
// the autosave (PUT /api/timeline, debounced; unsent edits kept in localStorage).

import { api, oneLine } from './api.js';

export const NONE = 'none'; // "annotated: nothing here" (class id 0)
const SAVE_DELAY_MS = 300;
const UNDO_LIMIT = 300;

// ------------------------------------------------------------------------------ words

/** The backend's word key: NFKD, lower case, letters and digits only. */
export function matchKey(word) {
  return String(word).normalize('NFKD').toLowerCase().replace(/[^\p{L}\p{N}]/gu, '');
}

/**
 * [start, end] of the occurrence-th (1-based) match of `word` (one or more tokens) in the
 * transcript, or null.
 * @param {Array<[number, number, string]>} words transcript
 */
export function wordSpan(words, word, occurrence) {
  const keys = words.map((w) => matchKey(w[2]));
  let target = String(word).split(/\s+/).map(matchKey).filter(Boolean);
  if (!target.length) target = [matchKey(word)];
  const n = target.length;
  let seen = 0;
  for (let i = 0; i + n <= keys.length; i++) {
    if (target.every((t, k) => keys[i + k] === t)) {
      seen += 1;
      if (seen === occurrence) return [words[i][0], words[i + n - 1][1]];
    }
  }
  return null;
}

/** {word, occurrence} of transcript word `index` (its text and how many times it came so far). */
export function occurrenceAt(words, index) {
  const key = matchKey(words[index][2]);
  let occurrence = 0;
  for (let i = 0; i <= index; i++) if (matchKey(words[i][2]) === key) occurrence += 1;
  return { word: words[index][2].replace(/^[^\p{L}\p{N}]+|[^\p{L}\p{N}]+$/gu, ''), occurrence };
}

/** Index of the transcript word overlapping [start, end] most (else the nearest), or -1. */
export function bestWord(words, start, end) {
  let best = -1;
  let score = -Infinity;
  words.forEach(([s, e, w], i) => {
    if (!matchKey(w)) return;
    const overlap = Math.min(end, e) - Math.max(start, s);
    const value = overlap > 0 ? overlap : -Math.abs((s + e) / 2 - (start + end) / 2) - 1000;
    if (value > score) {
      score = value;
      best = i;
    }
  });
  return best;
}

// ------------------------------------------------------------------------------ values

/** A value as the schema's class name (names, glosses and ids accepted), NONE for nothing. */
export function canonicalValue(group, value) {
  if (!group) return value;
  if (group.kind === 'float') {
    const v = Number(value);
    return Number.isFinite(v) ? v : value;
  }
  if (typeof value === 'number' && Number.isInteger(value)) {
    if (value === 0) return NONE;
    return group.classes[value - 1]?.name ?? value;
  }
  const key = String(value ?? '').trim().toLowerCase().replace(/\s+/g, ' ');
  if (['', 'none', 'null', '-'].includes(key)) return NONE;
  const hit = group.classes.find((c) => c.name.toLowerCase() === key)
    ?? group.classes.find((c) => String(c.gloss).toLowerCase() === key);
  return hit ? hit.name : String(value);
}

// ------------------------------------------------------------------------------ model <-> JSON

let nextId = 1;
export function newId() {
  nextId += 1;
  return `iv${nextId}`;
}

const round3 = (t) => Math.round(t * 1000) / 1000;

/**
 * The page's model of a timeline JSON object.
 * @param {object} json {intervals, words, defaults}
 * @param {Map<string, object>} groups group name -> info.groups entry
 * @returns {{intervals: Array<object>, defaults: object}} intervals: {id, group, start, end,
 *   value, word: null | {word, occurrence, pad_before, pad_after}}
 */
export function modelFromJSON(json, groups) {
  const intervals = [];
  for (const entry of json?.intervals ?? []) {
    for (const [group, value] of Object.entries(entry.labels ?? {})) {
      intervals.push({
        id: newId(),
        group,
        start: Number(entry.start),
        end: Number(entry.end),
        value: canonicalValue(groups.get(group), value),
        word: null,
      });
    }
  }
  for (const entry of json?.words ?? []) {
    const word = {
      word: String(entry.word),
      occurrence: Number(entry.occurrence ?? 1),
      pad_before: Number(entry.pad_before ?? 0),
      pad_after: Number(entry.pad_after ?? 0),
    };
    for (const [group, value] of Object.entries(entry.labels ?? {})) {
      intervals.push({
        id: newId(), group, start: 0, end: 0, value: canonicalValue(groups.get(group), value), word: { ...word },
      });
    }
  }
  const defaults = {};
  for (const [group, value] of Object.entries(json?.defaults ?? {})) {
    defaults[group] = canonicalValue(groups.get(group), value);
  }
  return { intervals, defaults };
}

/** The timeline JSON object of the model (intervals in the model's order; later ones win). */
export function modelToJSON(model) {
  const intervals = [];
  const words = [];
  const byWord = new Map();
  for (const iv of model.intervals) {
    if (iv.word) {
      const w = iv.word;
      const key = `${matchKey(w.word)}\u0000${w.occurrence}\u0000${w.pad_before}\u0000${w.pad_after}`;
      let entry = byWord.get(key);
      if (!entry) {
        entry = { word: w.word, occurrence: w.occurrence, labels: {} };
        if (w.pad_before) entry.pad_before = w.pad_before;
        if (w.pad_after) entry.pad_after = w.pad_after;
        byWord.set(key, entry);
        words.push(entry);
      }
      entry.labels[iv.group] = iv.value;
    } else {
      intervals.push({ start: round3(iv.start), end: round3(iv.end), labels: { [iv.group]: iv.value } });
    }
  }
  const defaults = {};
  for (const [g, v] of Object.entries(model.defaults)) if (v !== undefined && v !== null && v !== '') defaults[g] = v;
  return { intervals, words, defaults };
}

/** A stable text of a timeline JSON object (to compare two timelines). */
export function canonicalText(json, groups) {
  return JSON.stringify(modelToJSON(modelFromJSON(json, groups)));
}

// ------------------------------------------------------------------------------ the store

/**
 * The score and its history. Listeners get ('change' | 'save', detail) events.
 */
export class ScoreStore {
  /**
   * @param {Map<string, object>} groups group name -> info.groups entry
   * @param {(message: string) => void} onError shows a one-line error
   */
  constructor(groups, onError) {
    this.groups = groups;
    this.onError = onError;
    this.model = { intervals: [], defaults: {} };
    this.words = []; // transcript [[start, end, word], ...]
    this.duration = 0;
    this.undoStack = [];
    this.redoStack = [];
    this.listeners = new Set();
    this.savedText = JSON.stringify(modelToJSON(this.model)); // what the server holds
    this.saveState = 'saved'; // saved | pending | saving | error
    this.saveError = '';
    this.timer = null;
    this.inFlight = null;
    this.gesture = null;
    this.storageKey = 'gesturegen-studio:unsent';
    this.revision = 0;
  }

  on(fn) {
    this.listeners.add(fn);
  }

  emit(kind, detail) {
    for (const fn of this.listeners) fn(kind, detail);
  }

  // -- reading -------------------------------------------------------------------------
  /** The timeline JSON object of the current score. */
  json() {
    return modelToJSON(this.model);
  }

  text() {
    return JSON.stringify(this.json());
  }

  get dirty() {
    return this.text() !== this.savedText;
  }

  byId(id) {
    return this.model.intervals.find((iv) => iv.id === id) ?? null;
  }

  /** [start, end] where an interval is shown: its own times, or its word's (+ pads); null
   *  when its word is not in the transcript. */
  span(iv) {
    if (!iv.word) return [iv.start, iv.end];
    const hit = wordSpan(this.words, iv.word.word, iv.word.occurrence);
    if (!hit) return null;
    return [Math.max(0, hit[0] - iv.word.pad_before), hit[1] + iv.word.pad_after];
  }

  /** Intervals of one group, sorted by start, with their shown span. */
  lane(group) {
    return this.model.intervals
      .filter((iv) => iv.group === group)
      .map((iv) => ({ iv, span: this.span(iv) }))
      .sort((a, b) => (a.span?.[0] ?? -1) - (b.span?.[0] ?? -1));
  }

  /** Word-bound intervals whose word is not in the transcript. */
  unplaced() {
    return this.model.intervals.filter((iv) => iv.word && !this.span(iv));
  }

  // -- loading -------------------------------------------------------------------------
  /**
   * Take a timeline from the server (it already holds it: nothing to save).
   * @param {object} json timeline JSON object
   * @param {boolean} undoable keep the current score on the undo stack (a clip load or an
   *   import replaced it)
   */
  adopt(json, undoable) {
    const next = modelFromJSON(json, this.groups);
    const nextText = JSON.stringify(modelToJSON(next));
    const changed = nextText !== this.text();
    if (changed && undoable) this.pushUndo(this.snapshot());
    if (changed) this.model = next;
    this.savedText = nextText;
    this.setSaveState(this.dirty ? 'pending' : 'saved');
    if (changed) this.emit('change', { reason: 'load' });
  }

  setWords(words, duration) {
    this.words = words ?? [];
    this.duration = duration ?? 0;
    this.emit('change', { reason: 'words' });
  }

  // -- editing -------------------------------------------------------------------------
  snapshot() {
    return JSON.stringify(this.model);
  }

  pushUndo(snap) {
    this.undoStack.push(snap);
    if (this.undoStack.length > UNDO_LIMIT) this.undoStack.shift();
    this.redoStack = [];
  }

  /** Apply fn(model) as one undoable edit. */
  edit(fn, reason = 'edit') {
    const before = this.snapshot();
    fn(this.model);
    if (this.snapshot() === before) return false;
    this.pushUndo(before);
    this.changed(reason);
    return true;
  }

  /** Start a drag: live changes until endGesture() make one undo step. */
  beginGesture() {
    this.gesture = this.snapshot();
  }

  /** A live change during a drag (shown, not saved yet). */
  preview() {
    this.emit('change', { reason: 'preview' });
  }

  endGesture() {
    const before = this.gesture;
    this.gesture = null;
    if (before === null || before === this.snapshot()) {
      this.emit('change', { reason: 'preview' });
      return;
    }
    this.pushUndo(before);
    this.changed('edit');
  }

  undo() {
    if (!this.undoStack.length) return;
    this.redoStack.push(this.snapshot());
    this.model = JSON.parse(this.undoStack.pop());
    this.changed('undo');
  }

  redo() {
    if (!this.redoStack.length) return;
    this.undoStack.push(this.snapshot());
    this.model = JSON.parse(this.redoStack.pop());
    this.changed('redo');
  }

  changed(reason) {
    this.keepUnsent();
    this.setSaveState('pending');
    this.emit('change', { reason });
    this.scheduleSave();
  }

  // -- saving --------------------------------------------------------------------------
  setSaveState(state, error = '') {
    this.saveState = state;
    this.saveError = error;
    this.emit('save', { state, error });
  }

  scheduleSave() {
    clearTimeout(this.timer);
    this.timer = setTimeout(() => this.save().catch(() => {}), SAVE_DELAY_MS);
  }

  /** Send the score now (one request at a time). Resolves once the server holds it. */
  async save() {
    clearTimeout(this.timer);
    if (this.inFlight) {
      await this.inFlight.catch(() => {});
      if (!this.dirty) return;
    }
    if (!this.dirty) {
      this.setSaveState('saved');
      return;
    }
    const text = this.text();
    this.setSaveState('saving');
    this.inFlight = api.saveTimeline(JSON.parse(text));
    try {
      const answer = await this.inFlight;
      this.savedText = text;
      this.revision = answer?.revision ?? this.revision;
      if (this.dirty) {
        this.setSaveState('pending');
        this.scheduleSave();
      } else {
        this.clearUnsent();
        this.setSaveState('saved');
      }
    } catch (err) {
      const line = oneLine(err?.message ?? err);
      this.setSaveState('error', line);
      this.onError(`not saved: ${line}`);
      throw err;
    } finally {
      this.inFlight = null;
    }
  }

  /** Wait until the current score is saved (before generating); rejects when it fails. */
  async flush() {
    if (this.inFlight) await this.inFlight.catch(() => {});
    if (this.dirty) await this.save();
  }

  /** On page hide: send an unsaved score with keepalive (the browser finishes it). */
  saveOnHide() {
    if (!this.dirty) return;
    this.keepUnsent();
    try {
      api.saveTimeline(this.json(), true).then(
        (answer) => {
          this.savedText = this.text();
          this.revision = answer?.revision ?? this.revision;
          if (!this.dirty) this.clearUnsent();
        },
        () => {},
      );
    } catch {
      /* the edit stays in localStorage */
    }
  }

  // -- unsent edits (localStorage) ---------------------------------------------------------
  setStorageKey(project) {
    this.storageKey = `gesturegen-studio:${project}:unsent`;
  }

  keepUnsent() {
    try {
      localStorage.setItem(this.storageKey, JSON.stringify({ at: Date.now(), timeline: this.json() }));
    } catch {
      /* storage full or disabled: the page still holds the edit */
    }
  }

  clearUnsent() {
    try {
      localStorage.removeItem(this.storageKey);
    } catch {
      /* ignore */
    }
  }

  /** {at, timeline} of an edit the server never got (differs from what it holds), or null. */
  unsent() {
    try {
      const raw = localStorage.getItem(this.storageKey);
      if (!raw) return null;
      const kept = JSON.parse(raw);
      if (!kept?.timeline) return null;
      if (canonicalText(kept.timeline, this.groups) === this.savedText) {
        this.clearUnsent();
        return null;
      }
      return kept;
    } catch {
      return null;
    }
  }

  /** Put a kept edit back as an undoable edit (it is saved then). */
  restore(timeline) {
    const next = modelFromJSON(timeline, this.groups);
    this.edit((m) => {
      m.intervals = next.intervals;
      m.defaults = next.defaults;
    }, 'restore');
  }
}
