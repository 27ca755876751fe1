// explain.js: the "what the model receives" table: GET /api/versions/{vid}/explain?frame=k for
// the version shown as A at the frame under the cursor. One request at a time; while it runs
// the cursor may move on, and the latest frame is asked next (so playback updates it too).

import { api } from './api.js';
import { formatTime } from './timeaxis.js';

export class ExplainTable {
  /** @param {(message: string) => void} onError */
  constructor(onError) {
    this.head = document.getElementById('explain-head');
    this.body = document.querySelector('#explain tbody');
    this.onError = onError;
    this.want = null; // {vid, frame, key}
    this.shown = '';
    this.busy = false;
    this.last = null; // the last answer shown
    this.lastError = '';
  }

  /** Show the labels of version `vid` at `frame` (null vid: nothing to explain). */
  show(vid, frame) {
    if (!vid) {
      this.want = null;
      this.shown = '';
      this.last = null;
      this.head.textContent = 'Generate a version to see what the model received.';
      this.body.textContent = '';
      return;
    }
    this.want = { vid, frame, key: `${vid}@${frame}` };
    if (!this.busy) this.pump();
  }

  /** Ask again even if this frame is shown (a version changed under the same id). */
  refresh(vid, frame) {
    this.shown = '';
    this.show(vid, frame);
  }

  async pump() {
    this.busy = true;
    try {
      while (this.want && this.want.key !== this.shown) {
        const w = this.want;
        try {
          const answer = await api.explain(w.vid, w.frame);
          if (this.want) this.render(answer);
          this.lastError = '';
        } catch (err) {
          const line = String(err?.message ?? err);
          if (line !== this.lastError) this.onError(line); // the same error once, not per frame
          this.lastError = line;
        }
        this.shown = w.key;
      }
    } finally {
      this.busy = false;
    }
  }

  render(answer) {
    this.last = answer;
    const word = answer.word ? `“${answer.word}”` : 'no word';
    this.head.textContent = `frame ${answer.frame} · ${formatTime(answer.time)} · ${word}`;
    this.body.textContent = '';
    const all = answer.labels ?? [];
    const rows = all.filter((r) => r.value !== 'unannotated');
    for (const r of rows) {
      const tr = document.createElement('tr');
      tr.dataset.group = r.group;
      tr.dataset.value = r.value;
      const name = document.createElement('td');
      name.textContent = r.group.replace(/_/g, ' ');
      name.title = r.group;
      const value = document.createElement('td');
      const b = document.createElement('b');
      b.textContent = r.value;
      value.append(b);
      if (r.gloss && r.gloss !== r.value) {
        const small = document.createElement('small');
        small.textContent = r.gloss;
        value.append(small);
      }
      tr.append(name, value);
      this.body.append(tr);
    }
    const skipped = all.length - rows.length;
    if (skipped > 0) {
      const tr = document.createElement('tr');
      const td = document.createElement('td');
      td.colSpan = 2;
      td.className = 'hint';
      td.textContent = rows.length
        ? `${skipped} more group(s) unannotated (the model gestures freely there)`
        : 'every group unannotated: the model gestures freely';
      tr.append(td);
      this.body.append(tr);
    }
  }
}
