// player.js: the audio clock. The <audio> element (GET /api/audio) drives the time while it
// plays; without audio (or when the browser refuses to play) a wall clock runs instead.
// Play, pause, seek; listeners get the time on every animation frame while playing.

export class Player {
  /** @param {HTMLAudioElement} audio */
  constructor(audio) {
    this.audio = audio;
    this.duration = 0;
    this.time = 0;
    this.playing = false;
    this.wall = null; // {t0, at}: the wall clock when the audio cannot play
    this.pendingSeek = null; // {t, since}: a seek the element has not done yet
    this.listeners = new Set();
    this.raf = 0;
    audio.addEventListener('ended', () => this.pause(this.duration));
    audio.addEventListener('pause', () => {
      if (this.playing && !this.wall) this.stop();
    });
  }

  /** fn(time, playing) on every change of time or play state. */
  onTime(fn) {
    this.listeners.add(fn);
  }

  emit() {
    for (const fn of this.listeners) fn(this.time, this.playing);
  }

  /** Point the element at the project's audio (a new src for every new audio). */
  load(url, duration) {
    this.pause();
    this.duration = duration || 0;
    if (url) {
      if (this.audio.getAttribute('src') !== url) this.audio.src = url;
    } else {
      this.audio.removeAttribute('src');
      this.audio.load();
    }
    this.seek(Math.min(this.time, this.duration));
  }

  async play() {
    if (this.playing || !this.duration) return;
    if (this.time >= this.duration - 1e-3) this.seek(0);
    this.playing = true;
    this.wall = null;
    try {
      if (!this.audio.getAttribute('src')) throw new Error('no audio');
      this.audio.currentTime = this.time;
      this.pendingSeek = { t: this.time, since: performance.now() };
      await this.audio.play();
    } catch {
      this.wall = { t0: this.time, at: performance.now() }; // silent: run on the wall clock
    }
    this.tick();
  }

  pause(at) {
    const was = this.playing;
    this.playing = false;
    cancelAnimationFrame(this.raf);
    if (!this.audio.paused) this.audio.pause();
    if (at !== undefined) this.time = at;
    else if (was && !this.wall && !this.pendingSeek && this.audio.getAttribute('src')) {
      this.time = this.audio.currentTime;
    }
    this.wall = null;
    this.pendingSeek = null;
    this.emit();
  }

  stop() {
    this.pause();
  }

  toggle() {
    if (this.playing) this.pause();
    else this.play();
  }

  /** Jump to t seconds (clamped to the audio). */
  seek(t) {
    this.time = Math.min(Math.max(0, Number(t) || 0), this.duration || 0);
    if (this.playing && this.wall) this.wall = { t0: this.time, at: performance.now() };
    if (this.playing && !this.wall) this.pendingSeek = { t: this.time, since: performance.now() };
    try {
      if (this.audio.getAttribute('src') && this.audio.readyState > 0) this.audio.currentTime = this.time;
    } catch {
      /* not seekable yet: the time is kept here and set on play */
    }
    this.emit();
  }

  /** The audio element's time; until a seek before play has landed, the time asked for (a
   *  seek on an element still loading can be dropped: it is then asked again). */
  audioTime() {
    const p = this.pendingSeek;
    if (!p) return this.audio.currentTime;
    if (Math.abs(this.audio.currentTime - p.t) < 0.3) {
      this.pendingSeek = null;
      return this.audio.currentTime;
    }
    const waited = (performance.now() - p.since) / 1000;
    if (waited > 2) {
      this.pendingSeek = null; // the element cannot seek: follow it
      return this.audio.currentTime;
    }
    try {
      this.audio.currentTime = p.t;
    } catch {
      /* not seekable yet */
    }
    return p.t;
  }

  tick() {
    if (!this.playing) return;
    const now = this.wall
      ? this.wall.t0 + (performance.now() - this.wall.at) / 1000
      : this.audioTime();
    this.time = Math.min(now, this.duration);
    this.emit();
    if (this.time >= this.duration) {
      this.pause(this.duration);
      return;
    }
    this.raf = requestAnimationFrame(() => this.tick());
  }
}
