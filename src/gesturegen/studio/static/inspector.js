// inspector.js: the panel of the selected interval: its value (the schema's classes with their
// glosses), start and end, binding to a word (it then follows the word), delete.

import { NONE, bestWord, occurrenceAt } from './state.js';
import { valueColour } from './colours.js';

function el(tag, cls, text) {
  const node = document.createElement(tag);
  if (cls) node.className = cls;
  if (text !== undefined) node.textContent = text;
  return node;
}

export class Inspector {
  /** @param {object} opts {store, groups (Map), editor (ScoreEditor), onSeek(t)} */
  constructor(opts) {
    Object.assign(this, opts);
    this.title = document.getElementById('inspector-title');
    this.body = document.getElementById('inspector-body');
  }

  render() {
    const iv = this.editor.selected ? this.store.byId(this.editor.selected) : null;
    if (!iv) {
      this.renderEmpty();
      return;
    }
    const group = this.groups.get(iv.group);
    this.title.textContent = group?.title || iv.group;
    this.body.textContent = '';
    const name = el('div', 'row2');
    name.append(el('span', 'group-name', iv.group));
    this.body.append(name);
    this.body.append(this.valueChooser(iv, group));
    this.body.append(this.timeInputs(iv));
    this.body.append(this.wordBinding(iv));
    const foot = el('div', 'row2');
    const del = el('button', 'btn danger', 'Delete interval');
    del.id = 'delete-interval';
    del.title = 'Delete (Delete / Backspace)';
    del.addEventListener('click', () => this.deleteSelected());
    foot.append(del);
    this.body.append(foot);
  }

  renderEmpty() {
    this.title.textContent = 'Interval';
    this.body.textContent = '';
    this.body.append(el('p', 'hint',
      'Drag on an empty part of a lane to draw an interval; click one to choose its value, '
      + 'bind it to a word or delete it. The select at the left of a lane sets its default.'));
    const lost = this.store.unplaced();
    if (lost.length) {
      const p = el('p', 'hint word-bound',
        `${lost.length} word-bound label(s) match no word of the transcript:`);
      this.body.append(p);
      for (const iv of lost) {
        const row = el('div', 'row2');
        row.append(el('span', '', `${iv.group} = ${iv.value} on “${iv.word.word}” #${iv.word.occurrence}`));
        const rm = el('button', 'btn small danger', 'remove');
        rm.addEventListener('click', () => this.store.edit((m) => {
          m.intervals = m.intervals.filter((x) => x.id !== iv.id);
        }));
        row.append(rm);
        this.body.append(row);
      }
    }
  }

  valueChooser(iv, group) {
    const box = el('div', 'choices');
    box.id = 'value-chooser';
    box.dataset.testid = 'value-chooser';
    if (!group || group.kind === 'float') {
      const input = el('input');
      input.type = 'number';
      input.min = '0';
      input.max = '1';
      input.step = '0.05';
      input.value = String(iv.value);
      input.dataset.testid = 'value-number';
      input.addEventListener('change', () => {
        const v = Number(input.value);
        if (Number.isFinite(v)) this.setValue(iv.id, Math.min(1, Math.max(0, v)));
      });
      box.append(input);
      return box;
    }
    const options = [{ name: NONE, gloss: 'annotated: no gesture of this kind here' }, ...group.classes];
    for (const c of options) {
      const b = el('button', 'choice');
      b.type = 'button';
      b.dataset.testid = 'value-choice';
      b.dataset.value = c.name;
      if (c.name === iv.value) b.classList.add('on');
      const sw = el('i');
      sw.style.background = valueColour(group, c.name);
      b.append(sw, el('span', '', c.name === NONE ? 'nothing' : c.name), el('small', '', c.gloss));
      b.title = `${c.name} — ${c.gloss}`;
      b.addEventListener('click', () => this.setValue(iv.id, c.name));
      box.append(b);
    }
    return box;
  }

  setValue(id, value) {
    const iv = this.store.byId(id);
    if (!iv) return;
    this.editor.lastValue.set(iv.group, value);
    this.store.edit(() => {
      iv.value = value;
    });
  }

  timeInputs(iv) {
    const row = el('div', 'row2');
    const span = this.store.span(iv) ?? [iv.start, iv.end];
    const make = (label, key, value) => {
      const l = el('label', '', `${label} `);
      const input = el('input');
      input.type = 'number';
      input.step = '0.01';
      input.min = '0';
      input.value = value.toFixed(3);
      input.disabled = !!iv.word;
      input.dataset.testid = `interval-${key}`;
      input.addEventListener('change', () => {
        const v = Number(input.value);
        if (!Number.isFinite(v)) return;
        const target = this.store.byId(iv.id);
        if (!target) return;
        const start = key === 'start' ? v : target.start;
        const end = key === 'end' ? v : target.end;
        if (start < 0 || end <= start) {
          this.onMessage?.(`${iv.group}: needs 0 <= start < end (got ${start} – ${end})`);
          input.value = (key === 'start' ? target.start : target.end).toFixed(3);
          return;
        }
        this.store.edit(() => {
          target.start = start;
          target.end = end;
        });
      });
      l.append(input);
      return l;
    };
    row.append(make('start', 'start', span[0]), make('end', 'end', span[1]));
    return row;
  }

  wordBinding(iv) {
    const box = el('div');
    const words = this.store.words;
    if (iv.word) {
      const row = el('div', 'row2');
      row.append(el('span', 'word-bound', `follows “${iv.word.word}” #${iv.word.occurrence}`));
      const unbind = el('button', 'btn small', 'Unbind');
      unbind.id = 'unbind-word';
      unbind.addEventListener('click', () => this.unbind(iv.id));
      row.append(unbind);
      box.append(row);
      return box;
    }
    if (!words.length) {
      box.append(el('p', 'hint', 'Load words to bind this interval to a word.'));
      return box;
    }
    const row = el('div', 'row2');
    const select = el('select');
    select.id = 'bind-word-select';
    const best = bestWord(words, iv.start, iv.end);
    words.forEach(([s, , w], i) => {
      const o = el('option', '', `${w}  (${s.toFixed(2)} s)`);
      o.value = String(i);
      if (i === best) o.selected = true;
      select.append(o);
    });
    const bind = el('button', 'btn small', 'Bind to word');
    bind.id = 'bind-word';
    bind.title = 'The interval snaps to the word and follows it (B)';
    bind.addEventListener('click', () => this.bind(iv.id, Number(select.value)));
    row.append(select, bind);
    box.append(row);
    return box;
  }

  /** Bind interval `id` to transcript word `index` (default: the best overlapping word). */
  bind(id, index) {
    const iv = this.store.byId(id);
    const words = this.store.words;
    if (!iv || !words.length) return;
    const i = Number.isInteger(index) && index >= 0 ? index : bestWord(words, iv.start, iv.end);
    if (i < 0) return;
    const { word, occurrence } = occurrenceAt(words, i);
    if (!word) {
      this.onMessage?.(`word ${i + 1} (“${words[i][2]}”) has no letters or digits to bind to`);
      return;
    }
    this.store.edit(() => {
      iv.word = { word, occurrence, pad_before: 0, pad_after: 0 };
      iv.start = words[i][0];
      iv.end = words[i][1];
    });
    this.editor.render();
    this.render();
  }

  unbind(id) {
    const iv = this.store.byId(id);
    if (!iv?.word) return;
    const span = this.store.span(iv) ?? [iv.start, iv.end];
    this.store.edit(() => {
      iv.word = null;
      [iv.start, iv.end] = span;
    });
  }

  deleteSelected() {
    const id = this.editor.selected;
    if (!id) return;
    this.store.edit((m) => {
      m.intervals = m.intervals.filter((x) => x.id !== id);
    });
    this.editor.select(null);
  }
}
