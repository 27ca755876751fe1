// The study page: consent, one trial per screen, thank-you. Plain JS, no external resources.
//
// The rater id lives in the URL (?rater=ID) and in localStorage, so reopening the page
// continues at the first unanswered trial. The answer button waits until every video of the
// trial has been played through once (seeking ahead does not count); a video the browser
// cannot play at all unlocks the button after FALLBACK_MS. All URLs are relative, so the page
// also works behind a reverse proxy under a sub-path.
"use strict";

(function () {
  const FALLBACK_MS = 5000; // a video that fails to load: answerable after this long
  const WATCHED_SHARE = 0.9; // share of a video's duration that must have been played
  const CHOICES = {
    two: ["Left, clearly", "Left, slightly", "No difference", "Right, slightly", "Right, clearly"],
    descriptions: ["A, clearly", "A, rather", "Cannot tell", "B, rather", "B, clearly"],
  };

  const $ = (id) => document.getElementById(id);
  let study = null;
  let raterId = null;
  let current = null; // {trial, watched: [bool], value, shownAt, sending}

  class ApiError extends Error {
    constructor(message, status) {
      super(message);
      this.status = status;
    }
  }

  async function api(method, path, body) {
    const init = { method, headers: {} };
    if (body !== undefined) {
      init.headers["Content-Type"] = "application/json";
      init.body = JSON.stringify(body);
    }
    const response = await fetch(path, init);
    let data = null;
    try {
      data = await response.json();
    } catch (_) {
      data = null;
    }
    if (!response.ok) {
      const message = (data && data.error) || `the server answered ${response.status}`;
      throw new ApiError(message, response.status);
    }
    return data;
  }

  function show(state) {
    for (const id of ["loading", "consent", "trial", "done"]) $(id).hidden = id !== state;
    document.body.dataset.state = state;
    window.scrollTo(0, 0);
  }

  function showError(message) {
    const el = $("error");
    el.textContent = message ? `Something went wrong: ${message}` : "";
    el.hidden = !message;
  }

  function storageKey() {
    return `gesturegen-study-${study.id}`;
  }

  function remember(id) {
    try {
      localStorage.setItem(storageKey(), id);
    } catch (_) {
      // storage may be disabled; the id in the URL still resumes
    }
    const params = new URLSearchParams(location.search);
    params.set("rater", id);
    history.replaceState(null, "", `${location.pathname}?${params}`);
  }

  function remembered() {
    try {
      return localStorage.getItem(storageKey());
    } catch (_) {
      return null;
    }
  }

  async function start() {
    study = await api("GET", "api/study");
    $("instructions").textContent = study.instructions;
    const fromUrl = new URLSearchParams(location.search).get("rater");
    const id = fromUrl || remembered();
    if (id) {
      try {
        await api("GET", `api/rater/${encodeURIComponent(id)}`);
        raterId = id;
        remember(id);
        await nextTrial();
        return;
      } catch (err) {
        if (!(err instanceof ApiError) || err.status !== 404) throw err;
        raterId = fromUrl; // an id from the link that is not registered yet: used at consent
      }
    }
    show("consent");
  }

  async function consent() {
    $("start").disabled = true;
    try {
      const body = raterId ? { rater: raterId } : {};
      const state = await api("POST", "api/rater", body);
      raterId = state.rater;
      remember(raterId);
      await nextTrial();
    } catch (err) {
      $("start").disabled = false;
      showError(err.message);
    }
  }

  async function nextTrial() {
    const trial = await api("GET", `api/rater/${encodeURIComponent(raterId)}/trial`);
    showError("");
    if (trial.done) {
      if (trial.completion_code) {
        $("code").innerHTML = "";
        $("code").append("Your completion code: ");
        const strong = document.createElement("strong");
        strong.textContent = trial.completion_code;
        $("code").append(strong);
        $("code").hidden = false;
      }
      show("done");
      return;
    }
    render(trial);
  }

  function render(trial) {
    current = {
      trial,
      watched: trial.videos.map(() => false),
      value: null,
      shownAt: performance.now(),
      sending: false,
    };
    const section = $("trial");
    section.dataset.trialId = trial.trial_id;
    section.dataset.index = String(trial.index);
    $("progress").textContent = `Trial ${trial.index + 1} of ${trial.total}`;
    $("question").textContent = trial.question;
    renderVideos(trial.videos);
    renderDescriptions(trial.descriptions);
    renderAnswer(trial);
    $("next").disabled = true;
    updateHint();
    show("trial");
  }

  function renderVideos(urls) {
    const box = $("videos");
    box.innerHTML = "";
    const names = urls.length === 2 ? ["Left video", "Right video"] : ["Video"];
    const videos = [];
    urls.forEach((url, i) => {
      const figure = document.createElement("figure");
      figure.className = "stimulus";
      const video = document.createElement("video");
      video.src = url;
      video.preload = "auto";
      video.controls = true;
      video.playsInline = true;
      video.setAttribute("controlslist", "nodownload noplaybackrate");
      video.disablePictureInPicture = true;
      const caption = document.createElement("figcaption");
      const name = document.createElement("span");
      name.className = "name";
      name.textContent = names[i];
      const watched = document.createElement("span");
      watched.className = "watched";
      const play = document.createElement("button");
      play.type = "button";
      play.className = "secondary play";
      play.dataset.video = String(i);
      play.textContent = "Play";
      play.addEventListener("click", () => {
        if (video.ended) video.currentTime = 0;
        video.play().catch((err) => showError(`the video did not start (${err.message})`));
      });
      caption.append(name, watched, play);
      figure.append(video, caption);
      box.append(figure);
      videos.push(video);

      const check = () => {
        if (current.watched[i]) return;
        const d = video.duration;
        let played = 0;
        for (let k = 0; k < video.played.length; k++) {
          played += video.played.end(k) - video.played.start(k);
        }
        if ((isFinite(d) && d > 0 && played >= WATCHED_SHARE * d) || (video.ended && !isFinite(d))) {
          markWatched(i, watched, "watched");
        }
      };
      video.addEventListener("timeupdate", check);
      video.addEventListener("ended", () => {
        check();
        play.textContent = "Play again";
      });
      video.addEventListener("play", () => {
        for (const other of videos) if (other !== video && !other.paused) other.pause();
        showError("");
      });
      video.addEventListener("error", () => {
        watched.textContent = "this video could not be played";
        const trialId = current.trial.trial_id;
        setTimeout(() => {
          if (current && current.trial.trial_id === trialId) markWatched(i, watched, "");
        }, FALLBACK_MS);
      });
    });
  }

  function markWatched(i, label, text) {
    current.watched[i] = true;
    if (text) label.textContent = text;
    updateHint();
  }

  function renderDescriptions(descriptions) {
    const box = $("descriptions");
    box.innerHTML = "";
    box.hidden = !descriptions.length;
    descriptions.forEach((text, i) => {
      const p = document.createElement("p");
      const tag = document.createElement("strong");
      tag.textContent = `${"AB"[i]}: `;
      p.append(tag, text);
      box.append(p);
    });
  }

  function renderAnswer(trial) {
    const box = $("answer");
    box.innerHTML = "";
    if (study.scale.kind === "slider") {
      const wrap = document.createElement("div");
      wrap.className = "slider";
      const lo = document.createElement("span");
      lo.textContent = "not at all";
      const hi = document.createElement("span");
      hi.textContent = "completely";
      const input = document.createElement("input");
      input.type = "range";
      input.id = "slider";
      input.min = String(study.scale.min);
      input.max = String(study.scale.max);
      input.step = "1";
      input.value = String((study.scale.min + study.scale.max) / 2);
      input.setAttribute("aria-label", trial.question);
      const shown = document.createElement("span");
      shown.className = "value";
      shown.textContent = "move the slider to answer";
      const set = () => {
        current.value = Number(input.value);
        shown.textContent = `your answer: ${input.value}`;
        updateHint();
      };
      input.addEventListener("input", set);
      input.addEventListener("change", set);
      wrap.append(lo, input, hi, shown);
      box.append(wrap);
      return;
    }
    const labels = trial.descriptions.length ? CHOICES.descriptions : CHOICES.two;
    const group = document.createElement("fieldset");
    group.className = "choices";
    for (let v = study.scale.min; v <= study.scale.max; v++) {
      const label = document.createElement("label");
      const input = document.createElement("input");
      input.type = "radio";
      input.name = "choice";
      input.value = String(v);
      input.addEventListener("change", () => {
        current.value = v;
        updateHint();
      });
      label.append(input, labels[v - study.scale.min]);
      group.append(label);
    }
    box.append(group);
  }

  function updateHint() {
    if (!current) return;
    const allWatched = current.watched.every(Boolean);
    const answered = current.value !== null;
    let hint = "";
    if (!allWatched) {
      hint =
        current.watched.length > 1
          ? "Play both videos to the end (one after the other) to answer."
          : "Play the video to the end to answer.";
    } else if (!answered) {
      hint = "Now give your answer.";
    }
    $("hint").textContent = hint;
    $("next").disabled = !(allWatched && answered) || current.sending;
  }

  async function submit() {
    if (!current || current.sending) return;
    current.sending = true;
    $("next").disabled = true;
    for (const video of document.querySelectorAll("#videos video")) video.pause();
    try {
      await api("POST", `api/rater/${encodeURIComponent(raterId)}/answer`, {
        trial_id: current.trial.trial_id,
        value: current.value,
        rt_ms: Math.round(performance.now() - current.shownAt),
      });
      await nextTrial();
    } catch (err) {
      current.sending = false;
      updateHint();
      showError(err.message);
    }
  }

  $("agree").addEventListener("change", () => {
    $("start").disabled = !$("agree").checked;
  });
  $("start").addEventListener("click", consent);
  $("next").addEventListener("click", submit);
  start().catch((err) => {
    show("loading");
    showError(err.message);
  });
})();
