// PCG plan viewer: builds the step table from the embedded result, drives the step slider and
// highlights the selected step in the plan picture (ids written by service/archive/svg.py).
(function () {
  "use strict";
  const result = JSON.parse(document.getElementById("pcg-result").textContent);
  const steps = result.steps || [];
  const slider = document.getElementById("step-slider");
  const label = document.getElementById("step-label");
  const tbody = document.querySelector("#step-table tbody");
  const picture = document.getElementById("picture");
  const fmt = (v) => Number(v).toFixed(1);

  // Foothold n is placed at step placedAt[n]: 1..3 at the start, then one per step.
  const placedAt = {1: 0, 2: 0, 3: 0};
  let next = 4;
  steps.forEach((s, k) => { if (k > 0 && s.moved_limb) { placedAt[next++] = k; } });

  const summary = document.getElementById("summary");
  const diagnosis = result.diagnosis;
  const cert = result.certificate;
  const bound = !cert ? "" : cert.optimal
    ? " (proven optimal)"
    : ` (proven lower bound ${cert.lower_bound})`;
  const verdict = result.status === "no_path"
    ? "No path (proven)"
    : `Undecided (${result.undecided ? result.undecided.reason : "unknown"})`;
  summary.textContent = result.status === "found"
    ? `${result.exchanges} foothold exchanges${bound}, ${steps.length} postures`
    : `${verdict}${diagnosis && diagnosis.message ? ": " + diagnosis.message : ""}`;
  if (diagnosis) {
    const details = document.createElement("details");
    const title = document.createElement("summary");
    title.textContent = "diagnosis";
    const pre = document.createElement("pre");
    pre.id = "diagnosis";
    pre.textContent = JSON.stringify(diagnosis, null, 1);
    details.append(title, pre);
    summary.after(details);
  }

  function cell(tr, text, cls) {
    const td = document.createElement("td");
    td.textContent = text;
    if (cls) { td.className = cls; }
    tr.appendChild(td);
  }
  steps.forEach((s, k) => {
    const tr = document.createElement("tr");
    tr.dataset.step = String(k);
    cell(tr, String(k));
    cell(tr, s.moved_limb ? `limb ${s.moved_limb}` : "start", s.moved_limb ? `limb${s.moved_limb}` : "");
    for (let l = 0; l < 3; l++) {
      cell(tr, `${fmt(s.footholds[l])} (W${s.walls[l]})`, `limb${l + 1}`);
    }
    const m = s.moved_limb;
    cell(tr, m ? fmt(s.segments[m - 1][1] - s.segments[m - 1][0]) : "");
    tr.addEventListener("click", () => select(k));
    tbody.appendChild(tr);
  });
  if (!steps.length) {
    const tr = document.createElement("tr");
    cell(tr, "no steps");
    tbody.appendChild(tr);
  }

  slider.max = String(Math.max(0, steps.length - 1));
  slider.disabled = steps.length === 0;

  function svgRoot() { return picture.querySelector("svg"); }

  function highlight(k) {
    const svg = svgRoot();
    if (!svg) { return; }
    svg.querySelectorAll("g[id^='posture-']").forEach((g) => {
      g.classList.toggle("current", g.id === `posture-${k}`);
    });
    svg.querySelectorAll("g[id^='move-'], g[id^='segment-']").forEach((g) => {
      const j = Number(g.id.split("-")[1]);
      g.classList.toggle("future", j > k);
      g.classList.toggle("now", j === k);
    });
    svg.querySelectorAll("g[id^='foothold-']").forEach((g) => {
      g.classList.toggle("future", placedAt[Number(g.id.split("-")[1])] > k);
    });
  }

  function select(k) {
    if (!steps.length) { label.textContent = "no gait"; return; }
    k = Math.max(0, Math.min(steps.length - 1, k | 0));
    slider.value = String(k);
    slider.setAttribute("value", String(k));  // keep the attribute in step, for DOM readers
    document.body.dataset.step = String(k);
    const s = steps[k];
    label.textContent = k === 0
      ? `Step 0 of ${steps.length - 1}: start posture`
      : `Step ${k} of ${steps.length - 1}: limb ${s.moved_limb} moved to s = ${fmt(s.footholds[s.moved_limb - 1])}`;
    tbody.querySelectorAll("tr").forEach((tr) => {
      const on = tr.dataset.step === String(k);
      tr.classList.toggle("current", on);
      if (on) { tr.setAttribute("aria-current", "step"); } else { tr.removeAttribute("aria-current"); }
    });
    highlight(k);
  }

  slider.addEventListener("input", () => select(Number(slider.value)));
  document.getElementById("prev").addEventListener("click", () => select(Number(slider.value) - 1));
  document.getElementById("next").addEventListener("click", () => select(Number(slider.value) + 1));
  let timer = null;
  document.getElementById("play").addEventListener("click", (ev) => {
    if (timer) { clearInterval(timer); timer = null; ev.target.textContent = "Play"; return; }
    ev.target.textContent = "Pause";
    timer = setInterval(() => {
      const k = Number(slider.value) + 1;
      select(k >= steps.length ? 0 : k);
    }, 600);
  });

  const params = new URLSearchParams(location.search || location.hash.slice(1));
  select(Number(params.get("step") || 0));

  // An <img> cannot be styled from here: inline the picture when it can be fetched.
  const img = picture.querySelector("img");
  if (img && !svgRoot() && window.fetch) {
    fetch(img.getAttribute("src")).then((r) => (r.ok ? r.text() : Promise.reject(r.status)))
      .then((text) => {
        const doc = new DOMParser().parseFromString(text, "image/svg+xml");
        const svg = doc.documentElement;
        if (svg.nodeName.toLowerCase() !== "svg") { return; }
        img.replaceWith(document.importNode(svg, true));
        picture.dataset.inlined = "true";
        highlight(Number(slider.value));
      })
      .catch(() => { picture.dataset.inlined = "false"; });
  }
}());
