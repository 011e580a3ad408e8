// The operator's page: GET /api/admin/progress every 5 s with the admin token (kept in this tab's
// sessionStorage only), and the export download.
const KEY = "shapeGradingAdminToken";
const $ = (id) => document.getElementById(id);
let timer = null;

async function get(path) {
  const r = await fetch(path, { headers: { Authorization: "Bearer " + sessionStorage.getItem(KEY) } });
  if (!r.ok) {
    const data = await r.json().catch(() => ({}));
    throw new Error(data.error || r.statusText);
  }
  return r;
}

function cell(row, text) { const td = row.insertCell(); td.textContent = text; }

function render(p) {
  $("started").textContent = p.subjects.started;
  $("finished").textContent = p.subjects.finished;
  $("last-minute").textContent = p.judgments.last_minute;
  $("total").textContent = p.judgments.total;
  $("median").textContent = p.judgments.median_response_ms === null ? "–" :
    `${(p.judgments.median_response_ms / 1000).toFixed(1)} s`;
  $("catch").textContent = `${p.catch_trials.failed} of ${p.catch_trials.shown}`;
  const body = $("objects").tBodies[0];
  body.replaceChildren();
  for (const o of p.objects) {
    const row = body.insertRow();
    cell(row, o.object); cell(row, o.complete); cell(row, o.active);
    cell(row, o.target === null ? "–" : o.target);
    cell(row, o.target === null ? "–" : `${Math.round((100 * o.complete) / o.target)} %`);
    cell(row, o.abandoned);
  }
  $("abandoned-head").textContent = `abandoned (no answer for ${p.abandon_after_minutes} min)`;
  $("updated").textContent = `Updated ${p.time} (every 5 s). Each subject grades ` +
    `${p.objects_per_subject} object(s); catch rate ${p.catch_rate}.`;
  document.body.dataset.phase = "progress";
  $("progress").hidden = false;
}

async function refresh() {
  try {
    render(await (await get("/api/admin/progress")).json());
    $("message").textContent = "";
  } catch (e) {
    $("message").textContent = e.message;
  }
}

$("login").addEventListener("submit", (event) => {
  event.preventDefault();
  sessionStorage.setItem(KEY, $("token").value.trim());
  clearInterval(timer);
  refresh();
  timer = setInterval(refresh, 5000);
});

$("export").addEventListener("click", async () => {
  try {
    const blob = await (await get("/api/admin/export")).blob();
    const a = document.createElement("a");
    a.href = URL.createObjectURL(blob);
    a.download = "shape-grading-study.zip";
    a.click();
    URL.revokeObjectURL(a.href);
  } catch (e) {
    $("message").textContent = e.message;
  }
});

if (sessionStorage.getItem(KEY)) { refresh(); timer = setInterval(refresh, 5000); }
