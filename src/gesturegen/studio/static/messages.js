// messages.js: the message bar: every API error (and page error) as its one line, never
// lost: each line is kept in the history list of the session.

import { oneLine } from './api.js';

const $ = (id) => document.getElementById(id);

export class Messages {
  constructor() {
    this.bar = $('message');
    this.text = $('message-text');
    this.history = [];
    $('message-close').addEventListener('click', () => {
      this.bar.hidden = true;
    });
    $('message-history').addEventListener('click', () => this.showHistory());
  }

  /** Show one line (kind: 'error' | 'info'); every line is kept in the history. */
  show(line, kind = 'error') {
    const text = oneLine(line);
    if (!text) return;
    this.history.push({ at: new Date(), text, kind });
    this.text.textContent = text;
    this.text.title = text;
    this.bar.classList.toggle('info', kind === 'info');
    this.bar.dataset.kind = kind;
    this.bar.hidden = false;
  }

  error(line) {
    this.show(line, 'error');
  }

  info(line) {
    this.show(line, 'info');
  }

  /** Hide an info line (errors stay until dismissed). */
  clearInfo() {
    if (this.bar.dataset.kind === 'info') this.bar.hidden = true;
  }

  showHistory() {
    const list = $('history-list');
    list.textContent = '';
    for (const m of this.history.slice().reverse()) {
      const li = document.createElement('li');
      li.className = m.kind;
      li.textContent = `${m.at.toLocaleTimeString()}  ${m.text}`;
      list.append(li);
    }
    $('history-dialog').showModal();
  }
}
