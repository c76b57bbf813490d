// The session page, the main screen: the seven controls, presets, profile, derived figures,
// "Simulate" with progress and an always-visible stop button, and the session's trials.
import { ApiError, del, get, post } from "../api.js";
import { clear, fixed, g, h } from "../dom.js";
import { CONTROLS, PROFILES, derived, fieldProblem, gaitProblems } from "../gait.js";
import { keyFigures } from "./patient.js";

const SCENARIO_LABELS = { walk: "Walk (strides below)", stand: "Quiet standing (short check)" };

function storageKey(sessionId) {
  return `exogait:session:${sessionId}:controls`;
}

function controlRow(control, range, onInput) {
  const id = `ctl-${control.name}`;
  const label = range.label.charAt(0).toUpperCase() + range.label.slice(1);
  const plainLabel = control.name === "admittance" ? `${label} (compliance)` : label;
  const slider = h("input", {
    type: "range",
    id: `${id}-slider`,
    min: range.minimum,
    max: range.maximum,
    step: control.step,
    "aria-label": `${plainLabel} slider`,
    "aria-describedby": `${id}-help`,
  });
  const number = h("input", {
    type: "number",
    id,
    name: control.name,
    min: range.minimum,
    max: range.maximum,
    step: control.step,
    inputmode: "decimal",
    "aria-describedby": `${id}-help ${id}-error`,
  });
  const error = h("p", { class: "error", id: `${id}-error`, role: "alert" });
  slider.addEventListener("input", () => {
    number.value = slider.value;
    onInput();
  });
  number.addEventListener("input", () => {
    if (Number.isFinite(Number(number.value)) && number.value.trim() !== "") slider.value = number.value;
    onInput();
  });
  const row = h(
    "div",
    { class: "control", dataset: { name: control.name } },
    h("label", { for: id }, `${plainLabel} [${range.unit || "–"}]`),
    h("div", { class: "inputs" }, slider, number, h("span", { class: "unit" }, range.unit || "")),
    h("p", { class: "hint", id: `${id}-help` }, `${control.plain}. Valid ${g(range.minimum)}–${g(range.maximum)} ${range.unit}`.trimEnd() + "."),
    error,
  );
  return {
    row,
    get text() {
      return number.value;
    },
    set(value) {
      number.value = String(value);
      slider.value = String(value);
    },
    showError(message) {
      error.textContent = message || "";
      number.setAttribute("aria-invalid", message ? "true" : "false");
    },
  };
}

function trialSummary(trial) {
  const p = trial.parameters;
  const f = keyFigures(trial.metrics);
  const what =
    p.scenario === "stand"
      ? `standing ${g(p.duration_s ?? 0)} s`
      : `T_step ${g(p.t_step_s)} s · step ${g(p.step_length_m)} m · ${p.strides} strides`;
  const result = trial.metrics
    ? trial.metrics.fell
      ? "fell"
      : p.scenario === "stand"
        ? `mean vertical reaction ${fixed(trial.metrics.grf_vertical_mean_n, 0)} N`
        : `speed ${fixed(f.speed)} m/s · cadence ${fixed(f.cadence, 0)} steps/min`
    : trial.error || "";
  return `${what} · ${p.patient_profile} · ${result}`;
}

export async function sessionPage(main, sessionId, { state, onLeave }) {
  const session = await get(`/api/sessions/${sessionId}`);
  const patient = await get(`/api/patients/${session.patient_id}`);
  const ranges = { ...state.parameters.gait, ...state.parameters.control };
  const saved = JSON.parse(sessionStorage.getItem(storageKey(sessionId)) || "null");

  const derivedBox = h("dl", { class: "derived", id: "derived", "aria-live": "polite" });
  const formError = h("p", { class: "error", role: "alert", id: "form-error" });
  const rows = {};
  const remember = () => sessionStorage.setItem(storageKey(sessionId), JSON.stringify(currentTexts()));
  const onInput = () => {
    validate();
    remember();
  };
  for (const control of CONTROLS) rows[control.name] = controlRow(control, ranges[control.name], onInput);

  const profile = h(
    "select",
    { id: "trial-profile" },
    PROFILES.map((p) => h("option", { value: p.name }, p.label)),
  );
  profile.value = PROFILES.some((p) => p.name === patient.profile) ? patient.profile : "passive";
  profile.addEventListener("change", remember);
  const scenarios = state.parameters.scenarios;
  const scenario = h(
    "select",
    { id: "trial-scenario" },
    scenarios.map((name) => h("option", { value: name }, SCENARIO_LABELS[name] || name)),
  );
  scenario.value = scenarios.includes("walk") ? "walk" : scenarios[0];
  const strides = h("input", { id: "trial-strides", type: "number", min: 1, max: 50, step: 1, value: ranges.strides?.default ?? 10 });
  const duration = h("input", { id: "trial-duration", type: "number", min: 0.01, max: 600, step: 0.1, value: 2 });
  const stridesError = h("p", { class: "error", role: "alert", id: "trial-strides-error" });
  const durationError = h("p", { class: "error", role: "alert", id: "trial-duration-error" });
  const stridesRow = h("div", { class: "control" }, h("label", { for: "trial-strides" }, "Number of strides"), strides, stridesError);
  const durationRow = h("div", { class: "control" }, h("label", { for: "trial-duration" }, "Standing time [s]"), duration, durationError);
  const showScenario = () => {
    stridesRow.hidden = scenario.value !== "walk";
    durationRow.hidden = scenario.value !== "stand";
  };
  for (const el of [scenario, strides, duration]) el.addEventListener("input", () => { showScenario(); remember(); });

  function currentTexts() {
    const texts = Object.fromEntries(Object.entries(rows).map(([name, row]) => [name, row.text]));
    return { ...texts, patient_profile: profile.value, scenario: scenario.value, strides: strides.value, duration_s: duration.value };
  }

  function applyValues(values) {
    for (const [name, value] of Object.entries(values)) if (rows[name]) rows[name].set(value);
    if (values.patient_profile) profile.value = values.patient_profile;
    if (values.scenario && scenarios.includes(values.scenario)) scenario.value = values.scenario;
    if (values.strides !== undefined) strides.value = values.strides;
    if (values.duration_s !== undefined) duration.value = values.duration_s;
    showScenario();
    validate();
  }

  /** Browser-side checks, the server's rules and sentences; returns the request or null. */
  function validate() {
    const problems = {};
    const values = {};
    for (const [name, row] of Object.entries(rows)) {
      const problem = fieldProblem(name, row.text, ranges[name]);
      if (problem) problems[name] = problem;
      else values[name] = Number(row.text);
    }
    if (!Object.keys(problems).length) Object.assign(problems, gaitProblems(values));
    const request = { ...values, patient_profile: profile.value, scenario: scenario.value };
    if (scenario.value === "walk") {
      const problem = fieldProblem("strides", strides.value, ranges.strides, { whole: true });
      if (problem) problems.strides = problem;
      else request.strides = Number(strides.value);
    } else {
      const problem = fieldProblem("duration_s", duration.value, { minimum: 0.01, maximum: 600, unit: "s" });
      if (problem) problems.duration_s = problem;
      else request.duration_s = Number(duration.value);
    }
    showProblems(problems);
    const figures = Object.keys(problems).some((k) => ["t_step_s", "td_s", "step_length_m"].includes(k)) ? null : derived(values);
    clear(derivedBox).append(
      h("dt", {}, "Cadence"), h("dd", { id: "derived-cadence" }, figures ? `${fixed(figures.cadence_steps_per_min, 1)} steps/min` : "—"),
      h("dt", {}, "Walking speed"), h("dd", { id: "derived-speed" }, figures ? `${fixed(figures.speed_mps, 2)} m/s` : "—"),
      h("dt", {}, "Double support"), h("dd", { id: "derived-double" }, figures ? `${fixed(figures.double_support_percent, 1)} % of the stride` : "—"),
      h("dt", {}, "Stride time"), h("dd", {}, figures ? `${fixed(figures.stride_s, 2)} s` : "—"),
    );
    return Object.keys(problems).length ? null : request;
  }

  function showProblems(problems) {
    for (const [name, row] of Object.entries(rows)) row.showError(problems[name]);
    stridesError.textContent = problems.strides || "";
    durationError.textContent = problems.duration_s || "";
    const known = new Set([...Object.keys(rows), "strides", "duration_s"]);
    formError.textContent = Object.entries(problems).filter(([k]) => !known.has(k)).map(([, m]) => m).join("; ");
  }

  const presets = h(
    "div",
    { class: "presets", role: "group", "aria-label": "Presets" },
    Object.entries(state.parameters.presets).map(([key, preset]) =>
      h("button", { type: "button", id: `preset-${key}`, onclick: () => { applyValues(preset.values); remember(); } }, preset.label),
    ),
  );

  // -- running a trial ------------------------------------------------------------------
  const progress = h("progress", { id: "trial-progress", max: 100, value: 0, "aria-label": "Trial progress" });
  const progressText = h("span", { id: "trial-progress-text", "aria-live": "polite" }, "No trial running.");
  const simulate = h("button", { type: "submit", id: "simulate", class: "primary", form: "gait-form" }, "Simulate");
  const stop = h("button", { type: "button", id: "stop", class: "danger", disabled: true }, "Stop trial");
  let running = null; // {id, events, live}
  const liveBox = h("div", { class: "card live", id: "live-view", hidden: true });

  async function openLive(trialId) {
    try {
      const viewer = await post("/api/viewers", { trial_id: trialId, live: true });
      if (!running || running.id !== trialId) {
        await del(`/api/viewers/${viewer.token}`);
        return;
      }
      running.live = viewer.token;
      clear(liveBox).append(
        h("h2", {}, `Trial ${trialId}, live`),
        h("iframe", { src: viewer.page_url, id: "live-frame", title: `Live 3D view of trial ${trialId} while it runs` }),
      );
      liveBox.hidden = false;
    } catch {
      // the trial ended before its live view opened: its replay follows
    }
  }

  async function closeLive(token) {
    liveBox.hidden = true;
    clear(liveBox);
    if (token) await del(`/api/viewers/${token}`).catch(() => {});
  }

  function follow(trialId) {
    stop.disabled = false;
    simulate.disabled = true;
    const events = new EventSource(`/api/trials/${trialId}/events`);
    running = { id: trialId, events, live: null };
    openLive(trialId);
    events.onmessage = (message) => {
      const event = JSON.parse(message.data);
      progress.value = event.progress_percent;
      const where = [event.stride && `stride ${event.stride}`, event.phase].filter(Boolean).join(" · ");
      progressText.textContent = `Trial ${trialId}: ${event.status}, ${fixed(event.progress_percent, 0)} %${where ? ` · ${where}` : ""}${event.error ? ` · ${event.error}` : ""}`;
      if (["done", "failed", "cancelled", "interrupted"].includes(event.status)) finish();
    };
    events.onerror = () => {
      if (events.readyState === EventSource.CLOSED) finish();
    };
  }

  function finish() {
    if (running) {
      running.events.close();
      closeLive(running.live);
    }
    running = null;
    stop.disabled = true;
    simulate.disabled = false;
    refreshTrials();
  }

  stop.addEventListener("click", async () => {
    if (!running) return;
    try {
      await post(`/api/trials/${running.id}/cancel`);
    } catch (problem) {
      formError.textContent = problem.message;
    }
  });

  const form = h(
    "form",
    { class: "card controls", id: "gait-form", "aria-labelledby": "controls-title", novalidate: true },
    h("h2", { id: "controls-title" }, "Gait controls"),
    presets,
    h("div", { class: "control" }, h("label", { for: "trial-profile" }, "Patient profile"), profile),
    Object.values(rows).map((r) => r.row),
    h("div", { class: "control" }, h("label", { for: "trial-scenario" }, "Trial"), scenario),
    stridesRow,
    durationRow,
    formError,
  );
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    const request = validate();
    if (!request) {
      formError.textContent = formError.textContent || "Please correct the highlighted values; nothing was sent.";
      return;
    }
    simulate.disabled = true;
    try {
      const trial = await post(`/api/sessions/${sessionId}/trials`, request);
      progress.value = 0;
      progressText.textContent = `Trial ${trial.id} queued.`;
      follow(trial.id);
      refreshTrials();
    } catch (problem) {
      simulate.disabled = false;
      if (problem instanceof ApiError && Object.keys(problem.fields).length) showProblems(problem.fields);
      else formError.textContent = problem.message;
    }
  });

  const runPanel = h(
    "div",
    { class: "card run", id: "run-panel" },
    h("h2", {}, "What the exoskeleton would do"),
    derivedBox,
    h("div", { class: "run-buttons" }, simulate, stop),
    progress,
    progressText,
  );

  // -- the session's trials -------------------------------------------------------------
  const trialList = h("ul", { class: "list", id: "trial-list" });
  async function refreshTrials() {
    const fresh = await get(`/api/sessions/${sessionId}`);
    clear(trialList);
    if (!fresh.trials.length) trialList.append(h("li", { class: "empty" }, "No trial yet: set the gait and press Simulate."));
    for (const trial of [...fresh.trials].reverse()) {
      trialList.append(
        h(
          "li",
          { dataset: { trial: trial.id, status: trial.status } },
          h("strong", {}, `Trial ${trial.id}`),
          ` · ${trial.status} · `,
          trialSummary(trial),
          trial.recording
            ? [
                " ",
                h("a", { href: `#/trials/${trial.id}/replay`, class: "button" }, `Replay trial ${trial.id}`),
                h("a", { href: `/api/trials/${trial.id}/report.pdf`, class: "button", download: "" }, `PDF report of trial ${trial.id}`),
                h("a", { href: `/api/trials/${trial.id}/export/csv`, class: "button", download: "" }, `CSV of trial ${trial.id}`),
              ]
            : null,
        ),
      );
    }
    return fresh;
  }

  main.append(
    h(
      "section",
      { class: "page" },
      h("p", {}, h("a", { href: `#/patients/${patient.id}` }, `← Patient ${patient.code}`)),
      h("h1", {}, `Session of ${session.date} · patient ${patient.code}`),
      h("div", { class: "columns session" }, form, h("div", { class: "side" }, runPanel, h("div", { class: "card" }, h("h2", {}, "Trials of this session"), h("a", { href: `/api/sessions/${sessionId}/report.pdf`, download: "" }, "Session report (PDF)"), trialList))),
      liveBox,
    ),
  );
  applyValues(saved || state.parameters.presets.slow.values); // a new session starts from a gait measured to walk
  const fresh = await refreshTrials();
  const active = fresh.trials.find((t) => t.status === "queued" || t.status === "running");
  if (active) follow(active.id);
  onLeave(async () => {
    if (running) {
      running.events.close();
      await closeLive(running.live);
    }
  });
}
