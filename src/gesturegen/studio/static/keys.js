// keys.js: the keyboard shortcuts (space play/pause, G generate, Delete, arrows nudge, B bind,
// Ctrl+Z / Ctrl+Shift+Z / Ctrl+Y undo and redo, + - 0 zoom, Home/End, Esc, ? the list).

const $ = (id) => document.getElementById(id);

/** Move the selected interval (or, with none selected, the cursor) by `frames` frames. */
function nudge(app, dir, frames, endOnly) {
  const iv = app.editor.selected ? app.store.byId(app.editor.selected) : null;
  const step = (frames / (app.info.fps || 15)) * dir;
  if (!iv) {
    app.player.seek(app.player.time + step);
    return;
  }
  if (iv.word) {
    app.messages.info('a word-bound interval follows its word: unbind it to move it');
    return;
  }
  const [lo, hi] = app.editor.room(iv.group, iv.start, iv.end, iv.id);
  const minLen = 1 / (app.info.fps || 15);
  app.store.edit(() => {
    if (endOnly) {
      iv.end = Math.min(hi, Math.max(iv.start + minLen, iv.end + step));
    } else {
      const len = iv.end - iv.start;
      const start = Math.min(Math.max(lo, iv.start + step), hi - len);
      iv.start = start;
      iv.end = start + len;
    }
  });
}

/** The keydown handler of the page (ignored while typing in a field or a dialog is open). */
export function onKey(app, e) {
  const t = e.target;
  const typing = t && (t.tagName === 'INPUT' || t.tagName === 'TEXTAREA' || t.tagName === 'SELECT' || t.isContentEditable);
  const ctrl = e.ctrlKey || e.metaKey;
  const key = e.key;
  if (typing && key !== 'Escape') return;
  if (document.querySelector('dialog[open]') && key !== 'Escape') return;
  if (ctrl && (key === 'z' || key === 'Z')) {
    e.preventDefault();
    if (e.shiftKey) app.store.redo();
    else app.store.undo();
    return;
  }
  if (ctrl && (key === 'y' || key === 'Y')) {
    e.preventDefault();
    app.store.redo();
    return;
  }
  if (ctrl || e.altKey && !key.startsWith('Arrow')) return;
  switch (key) {
    case ' ':
      e.preventDefault();
      if (!app.project?.audio) break;
      app.player.toggle();
      break;
    case 'g':
    case 'G':
      e.preventDefault();
      app.generate();
      break;
    case 'Delete':
    case 'Backspace':
      if (app.editor.selected) {
        e.preventDefault();
        app.inspector.deleteSelected();
      }
      break;
    case 'ArrowLeft':
    case 'ArrowRight':
      e.preventDefault();
      nudge(app, key === 'ArrowLeft' ? -1 : 1, e.shiftKey ? 10 : 1, e.altKey);
      break;
    case 'b':
    case 'B':
      if (app.editor.selected) app.inspector.bind(app.editor.selected);
      break;
    case '?':
      $('help-dialog').showModal();
      break;
    case '+':
    case '=':
      app.axis.zoom(1.5);
      break;
    case '-':
      app.axis.zoom(1 / 1.5);
      break;
    case '0':
      app.axis.fit();
      break;
    case 'Home':
      app.player.seek(0);
      break;
    case 'End':
      app.player.seek(app.player.duration);
      break;
    case 'Escape':
      app.editor.select(null);
      for (const m of document.querySelectorAll('.menu-list')) m.hidden = true;
      break;
    default:
  }
}
