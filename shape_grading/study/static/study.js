// The study page: consent and subject form, trials (two candidates + reference), progress, resume,
// next object, completion code. State lives on the server; this page keeps the subject token (and,
// for the generic platform, the participant's resume secret) in localStorage. With a recruiting
// platform the page sends the platform's URL fields: a known participant is resumed
// (POST /api/resume), a new one gets the form first.
//
// The page rides out a server restart: a request that gets no answer (or 502/503/504) is sent
// again with a growing pause while the page says "Reconnecting…"; an answer carries its
// position, so the server stores it once even when it arrives twice. After a minute without the
// server the page asks the participant to keep the tab open and reload later, and keeps trying.
import { parseMesh, Viewer, Turntable } from "/static/viewer.js";

const TOKEN_KEY = "shapeGradingToken";
const RETRY_FIRST_MS = 500, RETRY_MAX_MS = 5000, OFFLINE_NOTICE_MS = 60000;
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

const sleep = (ms) => new Promise((resolve) => setTimeout(resolve, ms));

function connection(text) {
  $("connection").textContent = text || "";
  $("connection").hidden = !text;
}

// One request, sent again until the server answers: `read` turns the response into the result
// (a body cut off by a dying server counts as no answer).
async function request(method, path, body, read) {
  let wait = RETRY_FIRST_MS, since = null;
  for (;;) {
    const headers = { "Content-Type": "application/json" };
    if (token) headers.Authorization = "Bearer " + token;
    let result = null, answered = false;
    try {
      const r = await fetch(path, { method, headers,
                                    body: body === undefined ? undefined : JSON.stringify(body) });
      if (r.status === 429) {
        const seconds = Number(r.headers.get("Retry-After")) || 5;
        connection(`The study is busy; trying again in ${seconds} s…`);
        await sleep(1000 * seconds);
        continue;
      }
      if (![502, 503, 504].includes(r.status)) {
        result = await read(r);
        answered = true;
      }
    } catch (e) {
      if (e instanceof ApiError) { connection(null); throw e; }
    }
    if (answered) { connection(null); return result; }
    since = since === null ? Date.now() : since;
    connection(Date.now() - since < OFFLINE_NOTICE_MS ?
      "Reconnecting… (your answers so far are saved)" :
      "The study server cannot be reached. Keep this tab open and reload the page later: " +
      "your answers so far are saved, and this page keeps trying.");
    await sleep(wait * (0.8 + 0.4 * Math.random()));  // spread: pages do not all come at once
    wait = Math.min(1.6 * wait, RETRY_MAX_MS);
  }
}

async function readJson(r) {
  const text = await r.text();
  let data = {};
  try { data = text ? JSON.parse(text) : {}; } catch (e) { if (r.ok) throw e; }
  if (!r.ok) throw new ApiError(r.status, data.error || r.statusText);
  return data;
}

const api = (method, path, body) => request(method, path, body, readJson);

function meshUrl(kind, name) { return `/api/${kind}/${encodeURIComponent(name)}`; }

function loadMesh(url) {
  if (!meshCache.has(url)) {
    const p = request("GET", url, undefined, async (r) => {
      if (!r.ok) throw new ApiError(r.status, `${url}: HTTP ${r.status}`);
      return parseMesh(await r.arrayBuffer());
    });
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
  $("refused").hidden = phase !== "refused";
}

function setReady(value) {
  ready = value;
  $("progress").dataset.ready = value ? "1" : "0";
  $("trial").classList.toggle("busy", !value);
}

function say(text) { $("message").textContent = text || ""; }

function sentence(text) { return text.charAt(0).toUpperCase() + text.slice(1) + "."; }

function objects(n) { return n === 1 ? "1 object" : `${n} objects`; }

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
    $("progress-text").textContent =
      `${state.objects_done} of ${objects(state.objects_total)} graded`;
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
      $("done-text").textContent = state.objects_total === 1 ?
        "You graded the object of this study." :
        `You graded all ${state.objects_total} objects of this study.`;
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
  if (!ready || !state || !state.session || document.body.dataset.small === "1") return;
  setReady(false);
  const s = state.session;
  const body = { session: s.id, round: s.round, pair: [s.left, s.right],
                 winner: side === "left" ? s.left : s.right,
                 response_ms: Math.round(performance.now() - shownAt), position: s.judged };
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
    if (e.status !== 401) say(e.message);
    else if (config.recruitment) await enter();  // a stale token: the platform IDs again
    else { forgetToken(); showForm(); }
  }
}

function keepToken(value) { token = value; localStorage.setItem(TOKEN_KEY, token); }

function forgetToken() { token = null; localStorage.removeItem(TOKEN_KEY); }

function secretKey() { return "shapeGradingSecret:" + (participant.pid || ""); }

function withSecret(fields) {
  const secret = config.resume_secret ? localStorage.getItem(secretKey()) : null;
  return secret ? { ...fields, secret } : fields;
}

function refuse(message) {
  forgetToken();
  $("refused-text").textContent = sentence(message);
  setPhase("refused");
}

function showForm() {
  const fill = (select, values) => {
    if (select.options.length > 1) return;
    for (const v of values) select.add(new Option(v, v));
  };
  fill($("age-band"), config.age_bands);
  fill($("gender"), config.genders);
  if (config.consent !== null) {
    $("consent-text").innerHTML = config.consent_html;  // rendered by the server, HTML disabled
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
    if (participant) body.participant = withSecret(participant);
    const created = await api("POST", "/api/subjects", body);
    keepToken(created.token);
    if (created.resume_secret) localStorage.setItem(secretKey(), created.resume_secret);
    await show(await api("POST", "/api/sessions"));
  } catch (e) {
    if (e.status === 403) refuse(e.message); else say(e.message);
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

// A platform participant: their own subject, the form when they are new, or why not.
async function enter() {
  try {
    const known = await api("POST", "/api/resume", withSecret(participant));
    keepToken(known.token);
    await show(known);
  } catch (e) {
    if (e.status === 404) { forgetToken(); showForm(); }
    else if (e.status === 403) refuse(e.message);
    else say(e.message);
  }
}

// The study needs a window at least config.min_screen_width CSS pixels wide.
function checkScreen() {
  const min = config.min_screen_width;
  const small = min > 0 && window.innerWidth < min;
  document.body.dataset.small = small ? "1" : "0";
  $("small-screen").hidden = !small;
  if (small) {
    $("small-screen-text").textContent =
      `Please use a computer with a screen at least ${min} px wide: this study shows two ` +
      "shapes side by side with the reference below them, which does not fit on a phone or " +
      "a small tablet." + (screen.width >= min ? " On this screen, make the window wider." : "");
  }
}

function instruct() {
  if (!config.attention_checks) return;
  $("judge-hint").textContent = "Judge the overall shape, and trust your first impression: " +
    "for most pairs there is no right or wrong answer.";
  $("attention-checks").hidden = false;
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
  config = await api("GET", "/api/config");
  checkScreen();
  window.addEventListener("resize", checkScreen);
  instruct();
  if (config.recruitment) {
    const query = new URLSearchParams(location.search);
    participant = {};
    for (const name of config.recruitment.fields) participant[name] = query.get(name) || "";
    await enter();
    return;
  }
  if (token) await resync(); else showForm();
}

main();
