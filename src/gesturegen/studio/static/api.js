// api.js: the studio HTTP API (fetch wrappers). Every failure becomes an ApiError whose
// message is one line: the server's {"error": "..."} or a short description of what failed.

export class ApiError extends Error {
  /** @param {string} message one line  @param {number} status HTTP status (0: no answer) */
  constructor(message, status = 0) {
    super(message);
    this.name = 'ApiError';
    this.status = status;
  }
}

/** One line of text: newlines collapsed, long text cut. */
export function oneLine(text) {
  const line = String(text ?? '').replace(/\s+/g, ' ').trim();
  return line.length > 300 ? `${line.slice(0, 297)}...` : line;
}

async function errorOf(response, what) {
  let detail = '';
  try {
    const text = await response.text();
    try {
      const body = JSON.parse(text);
      detail = typeof body?.error === 'string' ? body.error
        : typeof body?.detail === 'string' ? body.detail
        : Array.isArray(body?.detail) ? body.detail.map((d) => d.msg ?? '').join('; ') : text;
    } catch {
      detail = text.startsWith('<') ? '' : text;
    }
  } catch {
    detail = '';
  }
  const line = oneLine(detail) || `${what}: HTTP ${response.status} ${response.statusText}`.trim();
  return new ApiError(line, response.status);
}

/**
 * fetch() with one-line errors.
 * @param {string} method
 * @param {string} path '/api/...'
 * @param {object} [opts] {json, form, keepalive, signal}
 * @returns {Promise<Response>} an ok response
 */
export async function request(method, path, opts = {}) {
  const init = { method, headers: {}, keepalive: !!opts.keepalive, signal: opts.signal };
  if (opts.json !== undefined) {
    init.headers['Content-Type'] = 'application/json';
    init.body = JSON.stringify(opts.json);
  } else if (opts.form !== undefined) {
    init.body = opts.form;
  }
  let response;
  try {
    response = await fetch(path, init);
  } catch (err) {
    if (err?.name === 'AbortError') throw err;
    throw new ApiError(`${method} ${path}: the studio server does not answer (${oneLine(err?.message ?? err)})`);
  }
  if (!response.ok) throw await errorOf(response, `${method} ${path}`);
  return response;
}

async function json(method, path, opts) {
  const response = await request(method, path, opts);
  try {
    return await response.json();
  } catch {
    throw new ApiError(`${method} ${path}: the answer is not JSON`, response.status);
  }
}

/** A multipart form from {name: value}; File/Blob values become file parts. */
function formOf(fields) {
  const form = new FormData();
  for (const [k, v] of Object.entries(fields)) form.append(k, v);
  return form;
}

export const api = {
  info: () => json('GET', '/api/info'),
  clips: () => json('GET', '/api/clips'),
  project: () => json('GET', '/api/project'),
  uploadAudio: (file) => json('POST', '/api/audio', { form: formOf({ audio: file }) }),
  pickClip: (clip) => json('POST', '/api/clip', { json: { clip } }),
  wordsFile: (file) => json('POST', '/api/words', { form: formOf({ words: file }) }),
  wordsText: (text) => json('POST', '/api/words', { form: formOf({ text }) }),
  transcribe: () => json('POST', '/api/words', { form: formOf({ transcribe: '1' }) }),
  saveTimeline: (timeline, keepalive = false) =>
    json('PUT', '/api/timeline', { json: { timeline }, keepalive }),
  saveSettings: (settings) => json('PUT', '/api/settings', { json: settings }),
  importTimeline: (file) => json('POST', '/api/timeline/import', { form: formOf({ file }) }),
  planTimeline: () => json('POST', '/api/timeline/plan'),
  generate: (name) => json('POST', '/api/generate', { json: name ? { name } : {} }),
  job: (id) => json('GET', `/api/jobs/${encodeURIComponent(id)}`),
  motion: (vid) => json('GET', `/api/versions/${encodeURIComponent(vid)}/motion`),
  explain: (vid, frame, signal) =>
    json('GET', `/api/versions/${encodeURIComponent(vid)}/explain?frame=${frame}`, { signal }),
  renameVersion: (vid, name) =>
    json('PATCH', `/api/versions/${encodeURIComponent(vid)}`, { json: { name } }),
  deleteVersion: (vid) => request('DELETE', `/api/versions/${encodeURIComponent(vid)}`),
  audioUrl: (revision) => `/api/audio?r=${encodeURIComponent(revision ?? 0)}`,
  timelineExportUrl: (format) => `/api/timeline/export?format=${encodeURIComponent(format)}`,
  versionExportUrl: (vid, format) =>
    `/api/versions/${encodeURIComponent(vid)}/export?format=${encodeURIComponent(format)}`,
};

function filenameOf(response, fallback) {
  const cd = response.headers.get('Content-Disposition') || '';
  const star = /filename\*\s*=\s*(?:UTF-8'')?([^;]+)/i.exec(cd);
  if (star) return decodeURIComponent(star[1].trim().replace(/^"|"$/g, ''));
  const plain = /filename\s*=\s*"?([^";]+)"?/i.exec(cd);
  return plain ? plain[1].trim() : fallback;
}

/**
 * Download an export: fetched first so that an error answer becomes a message, not a page.
 * @param {string} url
 * @param {string} fallbackName file name when the server gives none
 * @returns {Promise<string>} the file name saved
 */
export async function download(url, fallbackName) {
  const response = await request('GET', url);
  const blob = await response.blob();
  const name = filenameOf(response, fallbackName);
  const href = URL.createObjectURL(blob);
  const a = document.createElement('a');
  a.href = href;
  a.download = name;
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(href), 10000);
  return name;
}
