// app.js: the studio page's wiring: loads GET /api/info and the project, builds the score
// editor, viewer, player and explain table, and connects the top bar (load, words, import,
// export, generate), the versions list (A/B), the keyboard shortcuts, the message bar and
// the autosave. Exposes the app object as window.studio.

import { api, download, oneLine } from './api.js';
import { Messages } from './messages.js';
import { VersionList } from './versions.js';
import { onKey } from './keys.js';
import { ScoreStore } from './state.js';
import { TimeAxis, formatTime } from './timeaxis.js';
import { ScoreEditor } from './lanes.js';
import { Waveform } from './waveform.js';
import { Player } from './player.js';
import { Viewer } from './viewer.js';
import { ExplainTable } from './explain.js';
import { Inspector } from './inspector.js';
import { FIGURE } from './colours.js';

const $ = (id) => document.getElementById(id);
const GT = 'ground_truth';
const POLL_MS = 300;

/** A cheap fingerprint of the waveform peaks (tells two audio files of one name apart). */
function peaksSum(peaks) {
  let sum = 0;
  (peaks ?? []).forEach(([lo, hi], i) => {
    sum += (hi - lo) * ((i % 97) + 1);
  });
  return sum.toFixed(4);
}

// ------------------------------------------------------------------------------ the app

class Studio {
  constructor(info, messages) {
    this.info = info;
    this.messages = messages;
    this.groups = new Map(info.groups.map((g) => [g.name, g]));
    this.project = null;
    this.audioKey = '';
    this.motions = new Map(); // vid -> Promise<motion>
    this.view = { a: null, b: null, mode: 'single', gt: false };
    this.job = null;
    this.figureToken = 0;
    this.store = new ScoreStore(this.groups, (line) => messages.error(line));
    this.store.setStorageKey(info.project);
    this.axis = new TimeAxis();
    this.player = new Player($('audio'));
    this.waveform = new Waveform($('waveform'), this.axis);
    this.editor = new ScoreEditor({
      axis: this.axis,
      store: this.store,
      info,
      groups: this.groups,
      onSelect: () => this.inspector?.render(),
      onSeek: (t) => this.player.seek(t),
      onBindWord: (id, index) => this.inspector.bind(id, index),
      onMessage: (line) => messages.info(line),
    });
    this.inspector = new Inspector({
      store: this.store, groups: this.groups, editor: this.editor, onMessage: (l) => messages.error(l),
    });
    this.explain = new ExplainTable((line) => messages.error(line));
    this.versionList = new VersionList(this);
    this.viewer = null;
    try {
      this.viewer = new Viewer($('viewer'), info);
    } catch (err) {
      messages.error(`the 3D view cannot start (WebGL): ${oneLine(err?.message ?? err)}`);
    }
    this.wire();
  }

  /** The project state as the server gave it, with the score as it is on the page now. */
  get state() {
    return this.project && { ...this.project, timeline: this.store.json(), view: { ...this.view } };
  }

  // -- state from the server --------------------------------------------------------------
  viewKey() {
    return `gesturegen-studio:${this.info.project}:view`;
  }

  loadView() {
    try {
      Object.assign(this.view, JSON.parse(localStorage.getItem(this.viewKey()) || '{}'));
    } catch {
      /* defaults */
    }
  }

  saveView() {
    try {
      localStorage.setItem(this.viewKey(), JSON.stringify(this.view));
    } catch {
      /* ignore */
    }
  }

  /**
   * Take a project state (GET /api/project or any call that answers the state).
   * @param {object} state
   * @param {'adopt' | 'replace' | 'keep'} timeline 'adopt': the server's timeline (first
   *   load, no undo step); 'replace': the server's, as an undoable step (clip, import);
   *   'keep': the page's own if it has unsaved edits (else the server's)
   */
  applyState(state, timeline = 'keep') {
    this.project = state;
    $('project-name').textContent = state.name ? `· ${state.name}` : '';
    const audio = state.audio;
    const duration = audio?.duration ?? 0;
    const key = audio ? `${audio.file}|${audio.duration}|${audio.source}|${peaksSum(state.peaks)}` : '';
    if (key !== this.audioKey) {
      this.audioKey = key;
      this.player.load(audio ? api.audioUrl(state.revision) : null, duration);
      this.axis.setDuration(duration);
      this.motions.delete(GT);
    }
    $('audio-name').textContent = audio ? audio.file : 'audio';
    $('audio-name').title = audio ? `${audio.file} (${audio.source}, ${duration.toFixed(2)} s)` : '';
    this.waveform.setPeaks(state.peaks, duration);
    $('words-from').textContent = state.words?.length ? `words · ${state.words_from}` : 'words';
    this.store.setWords(state.words ?? [], duration);
    if (timeline === 'adopt') this.store.adopt(state.timeline, false);
    else if (timeline === 'replace') this.store.adopt(state.timeline, true);
    else if (!this.store.dirty) this.store.adopt(state.timeline, false);
    this.store.revision = state.revision ?? this.store.revision;
    this.applySettings(state.settings);
    const ids = new Set(state.versions.map((v) => v.id));
    for (const vid of [...this.motions.keys()]) if (vid !== GT && !ids.has(vid)) this.motions.delete(vid);
    if (this.view.a && !ids.has(this.view.a)) this.view.a = null;
    if (this.view.b && !ids.has(this.view.b) && !(this.view.b === GT && state.ground_truth)) this.view.b = null;
    if (!this.view.a && state.versions.length) this.view.a = state.versions[state.versions.length - 1].id;
    $('gt-toggle').hidden = !state.ground_truth;
    if (!state.ground_truth) this.view.gt = false;
    this.versionList.render();
    this.updateFigures();
    this.updateButtons();
    this.editor.render();
    this.inspector.render();
    this.onTime(this.player.time);
    const lost = this.store.unplaced().length;
    if (lost) this.messages.error(`${lost} word-bound label(s) match no word of the transcript (see the Interval panel)`);
  }

  applySettings(settings) {
    if (!settings) return;
    const set = (id, value) => {
      const input = $(id);
      if (document.activeElement !== input) input.value = value ?? '';
    };
    set('set-seed', settings.seed);
    set('set-temperature', settings.temperature);
    set('set-speaker', settings.speaker ?? '');
  }

  updateButtons() {
    const hasAudio = !!this.project?.audio;
    $('generate').disabled = !hasAudio || !!this.job;
    $('play').disabled = !hasAudio;
    $('scrub').disabled = !hasAudio;
    $('scrub').max = String(this.project?.audio?.duration ?? 0);
    for (const b of document.querySelectorAll('[data-version-export]')) b.disabled = !this.view.a;
    $('undo').disabled = !this.store.undoStack.length;
    $('redo').disabled = !this.store.redoStack.length;
    $('words-transcribe').hidden = !this.info.asr;
    $('load-clip').disabled = !this.info.corpus;
    $('load-clip').title = this.info.corpus
      ? `Pick one of the ${this.info.corpus.clips} clips of ${this.info.corpus.path}`
      : 'No corpus: start the studio with --corpus DIR';
  }

  /** Run an API call that answers the project state; errors go to the message bar. */
  async call(what, fn, timeline = 'keep') {
    try {
      const state = await fn();
      this.applyState(state, timeline);
      return state;
    } catch (err) {
      this.messages.error(err?.message ?? `${what} failed`);
      return null;
    }
  }

  // -- versions and figures ---------------------------------------------------------------
  /** The motion of a version ({fps, frames, positions}), fetched once. */
  versionMotion(vid) {
    if (!this.motions.has(vid)) {
      const p = api.motion(vid);
      this.motions.set(vid, p);
      p.catch(() => this.motions.delete(vid));
    }
    return this.motions.get(vid);
  }

  versionName(vid) {
    if (vid === GT) return 'ground truth';
    return this.project?.versions.find((v) => v.id === vid)?.name ?? vid;
  }

  async deleteVersion(vid) {
    await this.call('delete', () => api.deleteVersion(vid).then(() => api.project()));
  }

  /** Show version vid in slot 'a' or 'b' (null clears B). */
  selectVersion(slot, vid) {
    if (this.view[slot] === vid) return;
    this.view[slot] = vid;
    if (slot === 'b' && vid && this.view.mode === 'single') {
      this.view.mode = 'side';
      $('view-mode').value = 'side';
    }
    this.saveView();
    this.versionList.mark();
    this.updateButtons();
    this.updateFigures();
    this.onTime(this.player.time);
  }

  /** The figures to show now: A, B (side by side or overlaid), the ground truth overlay. */
  async updateFigures() {
    const token = ++this.figureToken;
    const { a, b, mode, gt } = this.view;
    const want = [];
    const side = mode === 'side' && b;
    if (a) want.push({ key: `a:${a}`, vid: a, colour: FIGURE.a, slot: side ? -0.5 : 0, label: `A · ${this.versionName(a)}` });
    if (b && mode !== 'single') {
      want.push({
        key: `b:${b}`, vid: b, colour: b === GT ? FIGURE.gt : FIGURE.b, slot: side ? 0.5 : 0,
        opacity: mode === 'overlay' ? 0.75 : 1, label: `B · ${this.versionName(b)}`,
      });
    }
    const gtOn = this.project?.ground_truth && (gt || (!a && !(this.project?.versions ?? []).length));
    if (gtOn && !(b === GT && mode !== 'single')) {
      want.push({ key: 'gt', vid: GT, colour: FIGURE.gt, slot: side ? -0.5 : 0, opacity: a ? 0.55 : 1, label: 'ground truth' });
    }
    let figures;
    try {
      figures = await Promise.all(want.map(async (f) => ({ ...f, motion: await this.versionMotion(f.vid) })));
    } catch (err) {
      if (token === this.figureToken) this.messages.error(err.message);
      return;
    }
    if (token !== this.figureToken) return;
    this.viewer?.setFigures(figures);
    this.viewer?.setTime(this.player.time);
    $('viewer-empty').hidden = figures.length > 0;
    $('viewer-empty').textContent = this.project?.audio
      ? 'Press Generate (G) to see the motion here.'
      : 'Load speech (Audio… or Corpus clip…), draw on the lanes, then Generate.';
    const legend = $('legend');
    legend.textContent = '';
    for (const f of figures) {
      const s = document.createElement('span');
      const dot = document.createElement('i');
      dot.style.background = `#${f.colour.toString(16).padStart(6, '0')}`;
      s.append(dot, document.createTextNode(f.label));
      legend.append(s);
    }
    if (mode !== 'single' && !b && a) {
      const s = document.createElement('span');
      s.textContent = 'pick a B version in the list to compare';
      legend.append(s);
    }
  }

  // -- time -----------------------------------------------------------------------------
  frameAt(t) {
    const fps = this.info.fps || 15;
    const v = this.project?.versions.find((x) => x.id === this.view.a);
    const n = v?.frames ?? Math.round((this.project?.audio?.duration ?? 0) * fps);
    return Math.max(0, Math.min(Math.round(t * fps), Math.max(0, n - 1)));
  }

  onTime(t, playing = this.player.playing) {
    this.editor.setTime(t);
    this.viewer?.setTime(t);
    const duration = this.project?.audio?.duration ?? 0;
    $('clock').textContent = `${formatTime(t)} / ${formatTime(duration)}`;
    const frame = this.frameAt(t);
    $('frame').textContent = `frame ${frame}`;
    if (document.activeElement !== $('scrub')) $('scrub').value = String(t);
    $('play').innerHTML = playing ? '&#x23F8;' : '&#x25B6;';
    if (playing) this.axis.reveal(t);
    this.explain.show(this.view.a, frame);
  }

  // -- generation -------------------------------------------------------------------------
  async generate() {
    if (this.job) return;
    if (!this.project?.audio) {
      this.messages.error('load audio first (a file or a corpus clip), then generate');
      return;
    }
    try {
      await this.store.flush();
    } catch (err) {
      this.messages.error(`generate: the score is not saved (${oneLine(err.message)}); fix it first`);
      return;
    }
    let job;
    try {
      job = (await api.generate()).job;
    } catch (err) {
      this.messages.error(err.message);
      return;
    }
    this.job = job;
    this.updateButtons();
    $('job').hidden = false;
    $('job-bar').style.width = '0%';
    $('job-message').textContent = 'starting…';
    this.messages.clearInfo();
    await this.poll(job);
  }

  async poll(job) {
    for (;;) {
      let st;
      try {
        st = await api.job(job);
      } catch (err) {
        this.messages.error(err.message);
        break;
      }
      $('job-bar').style.width = `${Math.round(100 * (st.progress ?? 0))}%`;
      $('job-message').textContent = st.message ?? '';
      if (st.state === 'done') {
        const previous = this.view.a;
        try {
          const state = await api.project();
          if (st.version) {
            this.view.a = st.version;
            if (previous && previous !== st.version) this.view.b = previous;
            this.saveView();
          }
          this.applyState(state);
        } catch (err) {
          this.messages.error(err.message);
        }
        break;
      }
      if (st.state === 'error') {
        this.messages.error(st.message || 'generation failed');
        break;
      }
      await new Promise((r) => setTimeout(r, POLL_MS));
    }
    this.job = null;
    $('job').hidden = true;
    this.updateButtons();
  }

  // -- exports ----------------------------------------------------------------------------
  async exportVersion(fmt) {
    const vid = this.view.a;
    if (!vid) return;
    this.messages.info(fmt === 'mp4' ? 'rendering the video…' : `exporting ${fmt}…`);
    try {
      const name = await download(api.versionExportUrl(vid, fmt), `${vid}.${fmt}`);
      this.messages.info(`saved ${name}`);
    } catch (err) {
      this.messages.error(err.message);
    }
  }

  async exportTimeline(fmt) {
    try {
      await this.store.flush();
      const name = await download(api.timelineExportUrl(fmt), `timeline.${fmt}`);
      this.messages.info(`saved ${name}`);
    } catch (err) {
      this.messages.error(err.message);
    }
  }

  // -- loading dialogs ---------------------------------------------------------------------
  async openClips() {
    const dialog = $('clip-dialog');
    const body = document.querySelector('#clip-table tbody');
    body.textContent = '';
    dialog.showModal();
    let clips;
    try {
      clips = (await api.clips()).clips;
    } catch (err) {
      dialog.close();
      this.messages.error(err.message);
      return;
    }
    const filter = $('clip-filter');
    const fill = () => {
      const q = filter.value.trim().toLowerCase();
      body.textContent = '';
      for (const c of clips) {
        if (q && !`${c.id} ${c.split}`.toLowerCase().includes(q)) continue;
        const tr = document.createElement('tr');
        tr.dataset.clip = c.id;
        tr.dataset.testid = 'clip-row';
        const cells = [c.id, c.split ?? '', `${Number(c.duration).toFixed(1)} s`, String(c.words ?? ''),
          c.annotated ? 'yes' : '—'];
        for (const text of cells) {
          const td = document.createElement('td');
          td.textContent = text;
          tr.append(td);
        }
        tr.addEventListener('click', () => this.pickClip(c.id));
        body.append(tr);
      }
    };
    filter.oninput = fill;
    fill();
  }

  async pickClip(id) {
    $('clip-dialog').close();
    this.messages.info(`loading clip ${id}…`);
    try {
      await this.store.flush();
    } catch {
      /* the unsaved score stays on the undo stack and in localStorage */
    }
    const state = await this.call('clip', () => api.pickClip(id), 'replace');
    if (state) this.messages.info(`loaded clip ${id}: its audio, words, labels (the score) and motion capture`);
  }

  async submitText() {
    const text = $('text-input').value;
    if (!text.trim()) {
      this.messages.error('type the words that are spoken first');
      return;
    }
    this.messages.info('aligning the words…');
    const state = await this.call('words', () => api.wordsText(text));
    if (state) {
      $('text-dialog').close();
      localStorage.removeItem(`${this.viewKey()}:text`);
      this.messages.info(`${state.words.length} words (${state.words_from})`);
    }
  }

  // -- settings ---------------------------------------------------------------------------
  async saveSettings() {
    const seed = $('set-seed').value;
    const temperature = $('set-temperature').value;
    const body = {
      seed: seed === '' ? null : Number(seed),
      temperature: temperature === '' ? null : Number(temperature),
      speaker: $('set-speaker').value || null,
    };
    for (const k of ['seed', 'temperature']) if (body[k] === null) delete body[k];
    try {
      const state = await api.saveSettings(body);
      this.applyState(state);
    } catch (err) {
      this.messages.error(err.message); // the inputs keep what was typed
    }
  }

  // -- wiring -----------------------------------------------------------------------------
  wire() {
    this.store.on((kind, detail) => {
      if (kind === 'save') {
        const s = $('save-status');
        s.dataset.state = detail.state;
        s.textContent = { saved: 'saved', pending: 'editing…', saving: 'saving…', error: 'not saved' }[detail.state];
        s.title = detail.error || '';
        return;
      }
      this.editor.render();
      if (detail.reason !== 'preview') this.inspector.render();
      this.updateButtons();
    });
    this.axis.onChange(() => {
      this.editor.render();
      this.waveform.draw();
    });
    this.player.onTime((t, playing) => this.onTime(t, playing));
    $('play').addEventListener('click', () => this.player.toggle());
    $('scrub').addEventListener('input', () => this.player.seek(Number($('scrub').value)));
    $('zoom-in').addEventListener('click', () => this.axis.zoom(1.5));
    $('zoom-out').addEventListener('click', () => this.axis.zoom(1 / 1.5));
    $('zoom-fit').addEventListener('click', () => this.axis.fit());
    $('undo').addEventListener('click', () => this.store.undo());
    $('redo').addEventListener('click', () => this.store.redo());
    $('generate').addEventListener('click', () => this.generate());
    $('help').addEventListener('click', () => $('help-dialog').showModal());
    $('save-status').addEventListener('click', () => {
      if (this.store.saveState === 'error') this.store.save().catch(() => {});
    });
    $('clear-timeline').addEventListener('click', () => {
      this.store.edit((m) => {
        m.intervals = [];
        m.defaults = {};
      });
      this.editor.select(null);
      this.messages.info('score cleared (Ctrl+Z brings it back)');
    });
    $('load-clip').addEventListener('click', () => this.openClips());
    $('audio-file').addEventListener('change', async (e) => {
      const file = e.target.files[0];
      e.target.value = '';
      if (!file) return;
      this.messages.info(`uploading ${file.name}…`);
      const state = await this.call('audio', () => api.uploadAudio(file));
      if (state) this.messages.info(`audio ${file.name}: ${state.audio.duration.toFixed(2)} s`);
    });
    $('words-file').addEventListener('change', async (e) => {
      const file = e.target.files[0];
      e.target.value = '';
      if (!file) return;
      const state = await this.call('words', () => api.wordsFile(file));
      if (state) this.messages.info(`${state.words.length} words from ${file.name}`);
    });
    $('words-text').addEventListener('click', () => {
      const draft = localStorage.getItem(`${this.viewKey()}:text`);
      if (draft && !$('text-input').value) $('text-input').value = draft;
      $('text-dialog').showModal();
    });
    $('text-input').addEventListener('input', () => {
      try {
        localStorage.setItem(`${this.viewKey()}:text`, $('text-input').value);
      } catch {
        /* ignore */
      }
    });
    $('text-submit').addEventListener('click', () => this.submitText());
    $('words-transcribe').addEventListener('click', async () => {
      this.messages.info('transcribing…');
      const state = await this.call('transcribe', () => api.transcribe());
      if (state) this.messages.info(`${state.words.length} words (${state.words_from})`);
    });
    $('timeline-file').addEventListener('change', async (e) => {
      const file = e.target.files[0];
      e.target.value = '';
      if (!file) return;
      try {
        await this.store.flush();
      } catch {
        /* kept on the undo stack */
      }
      const state = await this.call('import', () => api.importTimeline(file), 'replace');
      if (state) this.messages.info(`imported ${file.name} (Ctrl+Z goes back to the score before)`);
    });
    $('plan-timeline').addEventListener('click', async () => {
      try {
        await this.store.flush();
      } catch {
        /* kept on the undo stack */
      }
      this.messages.info('planning gestures from the words…');
      const state = await this.call('plan', () => api.planTimeline(), 'replace');
      if (state) this.messages.info('score planned from the words (Ctrl+Z goes back to the score before)');
    });
    for (const menuButton of document.querySelectorAll('[data-menu]')) {
      const menu = $(menuButton.dataset.menu);
      menuButton.addEventListener('click', (e) => {
        e.stopPropagation();
        menu.hidden = !menu.hidden;
      });
    }
    document.addEventListener('click', () => {
      for (const m of document.querySelectorAll('.menu-list')) m.hidden = true;
    });
    for (const b of document.querySelectorAll('[data-timeline-export]')) {
      b.addEventListener('click', () => this.exportTimeline(b.dataset.timelineExport));
    }
    for (const b of document.querySelectorAll('[data-version-export]')) {
      b.addEventListener('click', () => this.exportVersion(b.dataset.versionExport));
    }
    $('view-mode').addEventListener('change', () => {
      this.view.mode = $('view-mode').value;
      this.saveView();
      this.updateFigures();
    });
    $('show-gt').addEventListener('change', () => {
      this.view.gt = $('show-gt').checked;
      this.saveView();
      this.updateFigures();
    });
    $('reset-camera').addEventListener('click', () => this.viewer?.fit());
    const speaker = $('set-speaker');
    for (const name of ['', ...(this.info.speakers ?? []).filter((n) => n !== 'unknown')]) {
      const o = document.createElement('option');
      o.value = name;
      o.textContent = name || 'unknown speaker';
      speaker.append(o);
    }
    for (const id of ['set-seed', 'set-temperature', 'set-speaker']) {
      $(id).addEventListener('change', () => this.saveSettings());
    }
    document.addEventListener('keydown', (e) => onKey(this, e));
    document.addEventListener('keyup', (e) => {
      // space on a focused button would also press it: the shortcut is play / pause only
      if (e.key === ' ' && e.target?.tagName === 'BUTTON') e.preventDefault();
    });
    const hide = () => this.store.saveOnHide();
    document.addEventListener('visibilitychange', () => {
      if (document.visibilityState === 'hidden') hide();
    });
    window.addEventListener('pagehide', hide);
  }

  /** Offer back an edit the server never got (kept in localStorage). */
  offerUnsent() {
    const kept = this.store.unsent();
    if (!kept) return;
    const when = new Date(kept.at).toLocaleString();
    $('restore-text').textContent = `An edit of the score from ${when} did not reach the server. Restore it?`;
    $('restore').hidden = false;
    $('restore-yes').onclick = () => {
      $('restore').hidden = true;
      this.store.restore(kept.timeline);
      this.messages.info('the unsaved edit is back (Ctrl+Z undoes it)');
    };
    $('restore-no').onclick = () => {
      $('restore').hidden = true;
      this.store.clearUnsent();
    };
  }
}

// ------------------------------------------------------------------------------ start

async function start() {
  const messages = new Messages();
  window.studio = { ready: false, messages };
  let info;
  try {
    info = await api.info();
  } catch (err) {
    messages.error(err.message);
    window.studio.error = err.message;
    return;
  }
  let app;
  try {
    app = new Studio(info, messages);
    app.loadView();
    $('view-mode').value = app.view.mode;
    $('show-gt').checked = !!app.view.gt;
    window.studio = app;
    app.editor.measure();
    app.applyState(await api.project(), 'adopt');
    app.offerUnsent();
    app.ready = true;
  } catch (err) {
    messages.error(err?.message ?? String(err));
    if (app) app.error = err?.message;
  }
  window.addEventListener('error', (e) => messages.error(`page error: ${e.message}`));
  window.addEventListener('unhandledrejection', (e) => messages.error(`page error: ${e.reason?.message ?? e.reason}`));
}

start();
