// The study page: consent and subject form, trials (two candidates + reference), progress, resume,
// next object, completion code. State lives on the server; this page only keeps the subject token
// in localStorage. With a recruiting platform the page sends the platform's URL fields: a known
// participant is resumed (POST /api/resume), a new one gets the form first.
import { parseMesh, Viewer, Turntable } from "/static/viewer.js";

const TOKEN_KEY = "shapeGradingToken";
const $ = (id) => document.getElementById(id);

let config = null;
let state = null;          // last state from the server
let token = localStorage.getItem(TOKEN_KEY);
let shownAt = 0;           // performance.now() when the current pair became visible
let ready = false;         // accepting a choice for the current pair
let viewers = null;        // {left, right, reference}
let turntable = null;
const meshCache = new Map();   // url -> Promise(parsed mesh)
let participant = null;    // the platform's URL fields, when the study recruits from one

class ApiError extends Error {
  constructor(status, message) { super(message); this.status = status; }
}

async function api(method, path, body) {
  const headers = { "Content-Type": "application/json" };
  if (token) headers.Authorization = "Bearer " + token;
  const r = await fetch(path, { method, headers, body: body === undefined ? undefined : JSON.stringify(body) });
  const data = await r.json().catch(() => ({}));
  if (!r.ok) throw new ApiError(r.status, data.error || r.statusText);
  return data;
}

function meshUrl(kind, name) { return `/api/${kind}/${encodeURIComponent(name)}`; }

function loadMesh(url) {
  if (!meshCache.has(url)) {
    const p = fetch(url).then((r) => {
      if (!r.ok) throw new Error(`${url}: HTTP ${r.status}`);
      return r.arrayBuffer();
    }).then(parseMesh);
    p.catch(() => meshCache.delete(url));
    meshCache.set(url, p);
  }
  return meshCache.get(url);
}

function setPhase(phase) {
  document.body.dataset.phase = phase;
  $("subject-form").hidden = phase !== "form";
  $("trial").hidden = phase !== "trial";
  $("done").hidden = phase !== "done" && phase !== "finished";
}

function setReady(value) {
  ready = value;
  $("progress").dataset.ready = value ? "1" : "0";
  $("trial").classList.toggle("busy", !value);
}

function say(text) { $("message").textContent = text || ""; }

function ensureViewers() {
  if (viewers) return;
  viewers = {
    left: new Viewer($("view-left"), config.render),
    right: new Viewer($("view-right"), config.render),
    reference: new Viewer($("view-reference"), config.render),
  };
  const canvases = [$("view-left"), $("view-right"), $("view-reference")];
  turntable = new Turntable(Object.values(viewers), canvases);
  window.studyTurntable = turntable;  // read by the browser test (frame counter)
  turntable.start();
}

async function show(newState) {
  state = newState;
  window.studyState = state;
  const s = state.session;
  if (!s) {
    setReady(false);
    const left = state.objects_total - state.objects_done;
    $("progress-text").textContent = `${state.objects_done} of ${state.objects_total} objects graded`;
    $("progress-bar").style.width = "100%";
    $("done-title").textContent = state.objects_done === 0 ? "Welcome" : "Thank you!";
    const c = state.completion;
    $("completion").hidden = !(c && c.code);
    if (c && c.code) {
      $("completion-code").textContent = c.code;
      $("completion-link-line").hidden = !c.url;
      if (c.url) $("completion-link").href = c.url;
    }
    if (state.next_object) {
      $("done-text").textContent = state.objects_done === 0 ? "Press the button to begin." :
        `Object ${state.objects_done} of ${state.objects_total} is done. ` +
        `${left} more to go — continue with the next object whenever you like.`;
      $("next").hidden = false;
      setPhase("done");
    } else {
      $("done-text").textContent = `You graded all ${state.objects_total} objects of this study.`;
      $("next").hidden = true;
      setPhase("finished");
    }
    return;
  }
  setPhase("trial");
  ensureViewers();
  setReady(false);
  const k = Math.min(s.judged + 1, s.total);
  $("progress-text").textContent =
    `Object ${state.objects_done + 1} of ${state.objects_total} · round ${s.round}/${s.rounds} · ` +
    `judgment ${k}/${s.total}`;
  $("progress-bar").style.width = `${(100 * s.judged) / s.total}%`;
  $("progress").dataset.judged = String(s.judged);
  const [left, right, reference] = await Promise.all([
    loadMesh(meshUrl("mesh", s.left)), loadMesh(meshUrl("mesh", s.right)),
    loadMesh(meshUrl("reference", s.object)),
  ]);
  if (state.session !== s) return;  // a newer state arrived meanwhile
  for (const v of Object.values(viewers)) v.setStyle(s.render);  // the session's own style
  viewers.left.setMesh(left);
  viewers.right.setMesh(right);
  viewers.reference.setMesh(reference);
  // warm the cache with the session's other meshes (the next pairs are not known yet)
  for (const name of s.stimuli) loadMesh(meshUrl("mesh", name));
  shownAt = performance.now();
  window.studyShown = (window.studyShown || 0) + 1;  // pairs shown so far (read by the browser test)
  setReady(true);
}

async function choose(side) {
  if (!ready || !state || !state.session) return;
  setReady(false);
  const s = state.session;
  const body = { session: s.id, round: s.round, pair: [s.left, s.right],
                 winner: side === "left" ? s.left : s.right,
                 response_ms: Math.round(performance.now() - shownAt) };
  try {
    say("");
    await show(await api("POST", "/api/judgments", body));
  } catch (e) {
    say(e.message);
    await resync();
  }
}

async function resync() {
  try {
    await show(await api("GET", "/api/state"));
  } catch (e) {
    if (e.status === 401) { forgetToken(); showForm(); } else say(e.message);
  }
}

function forgetToken() { token = null; localStorage.removeItem(TOKEN_KEY); }

function showForm() {
  const fill = (select, values) => {
    if (select.options.length > 1) return;
    for (const v of values) select.add(new Option(v, v));
  };
  fill($("age-band"), config.age_bands);
  fill($("gender"), config.genders);
  if (config.consent !== null) {
    $("consent-text").textContent = config.consent;  // shown as text, never as markup
    $("consent").hidden = false;
    $("consent-box").required = true;
  }
  setPhase("form");
}

async function start(event) {
  event.preventDefault();
  $("start").disabled = true;
  try {
    const body = { age_band: $("age-band").value || null, gender: $("gender").value || null };
    if (config.consent !== null) body.consent = $("consent-box").checked;
    if (participant) body.participant = participant;
    const created = await api("POST", "/api/subjects", body);
    token = created.token;
    localStorage.setItem(TOKEN_KEY, token);
    await show(await api("POST", "/api/sessions"));
  } catch (e) {
    say(e.message);
  } finally {
    $("start").disabled = false;
  }
}

async function nextObject() {
  $("next").disabled = true;
  try { await show(await api("POST", "/api/sessions")); }
  catch (e) { say(e.message); await resync(); }
  finally { $("next").disabled = false; }
}

function wireInput() {
  for (const side of ["left", "right"]) {
    $(`view-${side}`).addEventListener("click", () => {
      if (turntable && turntable.lastDrag > 6) return;  // that was a drag, not a choice
      choose(side);
    });
  }
  document.addEventListener("keydown", (e) => {
    if (e.repeat || document.body.dataset.phase !== "trial") return;
    if (e.key === "ArrowLeft" || e.key === "1") choose("left");
    else if (e.key === "ArrowRight" || e.key === "2") choose("right");
  });
  $("subject-form").addEventListener("submit", start);
  $("next").addEventListener("click", nextObject);
}

async function main() {
  wireInput();
  try {
    config = await api("GET", "/api/config");
  } catch (e) {
    say("The study server is not reachable: " + e.message);
    return;
  }
  if (config.recruitment) {
    const query = new URLSearchParams(location.search);
    participant = {};
    for (const name of config.recruitment.fields) participant[name] = query.get(name) || "";
    try {
      const known = await api("POST", "/api/resume", participant);
      token = known.token;
      localStorage.setItem(TOKEN_KEY, token);
      await show(known);
    } catch (e) {
      if (e.status === 404) { forgetToken(); showForm(); } else say(e.message);
    }
    return;
  }
  if (token) await resync(); else showForm();
}

main();
