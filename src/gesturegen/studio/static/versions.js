// versions.js: the versions list: one item per generated version (and the ground truth of a
// loaded clip) with its A and B buttons, rename (double-click) and delete (two clicks).

import { api } from './api.js';

const GT = 'ground_truth';

export class VersionList {
  /** @param {object} app the Studio (its view, project, selectVersion, applyState, messages) */
  constructor(app) {
    this.app = app;
    this.list = document.getElementById('versions');
  }

  /** Rebuild the list from the project state. */
  render() {
    const list = this.list;
    list.textContent = '';
    const versions = this.app.project?.versions ?? [];
    if (!versions.length && !this.app.project?.ground_truth) {
      const li = document.createElement('li');
      li.className = 'empty';
      li.textContent = 'No versions yet: press Generate (G).';
      list.append(li);
    }
    const items = versions.map((v) => ({ ...v, gt: false })).reverse(); // newest first
    if (this.app.project?.ground_truth) items.push({ id: GT, name: 'ground truth (mocap)', gt: true });
    for (const v of items) list.append(this.item(v));
  }

  /** The item of version v ({id, name, seed, ...} or the ground truth, gt: true). */
  item(v) {
    const li = document.createElement('li');
    li.dataset.testid = 'version-item';
    li.dataset.version = v.id;
    li.classList.toggle('is-a', this.app.view.a === v.id);
    li.classList.toggle('is-b', this.app.view.b === v.id);
    for (const slot of ['a', 'b']) {
      const b = document.createElement('button');
      b.className = 'ab';
      b.dataset.slot = slot;
      b.textContent = slot.toUpperCase();
      b.title = slot === 'a' ? 'Show as A (explained, exported)' : 'Show as B (compare)';
      b.classList.toggle('on', this.app.view[slot] === v.id);
      b.disabled = slot === 'a' && v.gt;
      b.addEventListener('click', (e) => {
        e.stopPropagation();
        this.app.selectVersion(slot, this.app.view[slot] === v.id && slot === 'b' ? null : v.id);
      });
      li.append(b);
    }
    const name = document.createElement('span');
    name.className = 'vname';
    name.textContent = v.name;
    if (!v.gt) {
      const small = document.createElement('small');
      small.textContent = `seed ${v.seed} · T ${v.temperature}${v.speaker ? ` · ${v.speaker}` : ''}`;
      name.append(small);
      name.title = `${v.id} · ${v.created ?? ''} · ${v.frames} frames — double-click to rename`;
      name.addEventListener('dblclick', () => this.rename(v, name));
    }
    li.append(name);
    if (!v.gt) {
      const del = document.createElement('button');
      del.className = 'vdel';
      del.textContent = '×';
      del.title = 'Delete this version (click twice)';
      del.dataset.testid = 'version-delete';
      del.addEventListener('click', (e) => {
        e.stopPropagation();
        if (del.dataset.armed) this.app.deleteVersion(v.id);
        else {
          del.dataset.armed = '1';
          del.textContent = 'delete?';
          setTimeout(() => {
            delete del.dataset.armed;
            del.textContent = '×';
          }, 3000);
        }
      });
      li.append(del);
    } else {
      li.append(document.createElement('span'));
    }
    li.addEventListener('click', () => {
      if (!v.gt) this.app.selectVersion('a', v.id);
    });
    return li;
  }

  /** Rename in place: an input over the name; Enter or leaving it saves, Escape cancels. */
  rename(v, node) {
    const input = document.createElement('input');
    input.value = v.name;
    node.textContent = '';
    node.append(input);
    input.focus();
    input.select();
    let done = false;
    const finish = async (save) => {
      if (done) return;
      done = true;
      const name = input.value.trim();
      if (save && name && name !== v.name) {
        try {
          this.app.applyState(await api.renameVersion(v.id, name));
          return;
        } catch (err) {
          this.app.messages.error(err.message);
          done = false; // keep what was typed; try again or Escape
          input.focus();
          return;
        }
      }
      this.render();
    };
    input.addEventListener('keydown', (e) => {
      e.stopPropagation();
      if (e.key === 'Enter') finish(true);
      if (e.key === 'Escape') finish(false);
    });
    input.addEventListener('blur', () => finish(true));
    input.addEventListener('click', (e) => e.stopPropagation());
  }

  /** Mark the A and B items of the versions list (in place: a double-click still lands). */
  mark() {
    for (const li of document.querySelectorAll('#versions [data-version]')) {
      const vid = li.dataset.version;
      li.classList.toggle('is-a', this.app.view.a === vid);
      li.classList.toggle('is-b', this.app.view.b === vid);
      for (const b of li.querySelectorAll('.ab')) b.classList.toggle('on', this.app.view[b.dataset.slot] === vid);
    }
  }
}
