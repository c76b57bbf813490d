// The seven therapist controls of the patent, the browser's validation (the
// same rules and the same sentences as the server: controller/parameters.py, controller/gait.py)
// and the clinical figures derived from them; the presets come from /api/parameters.
import { g } from "./dom.js";

export const CONTROLS = [
  { name: "t_step_s", table: "gait", step: 0.01, plain: "time for one step" },
  { name: "td_s", table: "gait", step: 0.005, plain: "half the time both feet are on the ground (double stance lasts 2·td)" },
  { name: "foot_distance_m", table: "gait", step: 0.005, plain: "side-to-side distance between the feet" },
  { name: "step_length_m", table: "gait", step: 0.01, plain: "how far the body moves forward at each step" },
  { name: "swing_height_m", table: "gait", step: 0.005, plain: "how high the swinging foot is lifted" },
  {
    name: "admittance",
    table: "control",
    step: 0.001,
    plain: "compliance: 0 = stiff, the exoskeleton leads; higher = the patient's own effort moves the joints more",
  },
  { name: "knee_weight", table: "control", step: 0.01, plain: "how strongly the knees follow the textbook knee pattern" },
];

export const PROFILES = [
  { name: "passive", label: "Passive (the exoskeleton does the work)" },
  { name: "healthy", label: "Healthy walker (patient helps evenly)" },
  { name: "hemiparetic-left", label: "Hemiparetic, left side weak" },
  { name: "hemiparetic-right", label: "Hemiparetic, right side weak" },
  { name: "weak-bilateral", label: "Weak on both sides (30 % effort)" },
  { name: "spastic-knee-right", label: "Spastic right knee (resists fast flexion)" },
  { name: "long-step", label: "Wants a longer step than programmed" },
];

function describe(range) {
  return `between ${g(range.minimum)} and ${g(range.maximum)} ${range.unit}`.trimEnd();
}

function repr(text) {
  return `'${String(text).replaceAll("\\", "\\\\").replaceAll("'", "\\'")}'`;
}

/** The message for one field, or null: exactly the server's sentence for the same input. */
export function fieldProblem(name, text, range, { whole = false } = {}) {
  const trimmed = String(text).trim();
  const value = trimmed === "" ? NaN : Number(trimmed);
  if (!Number.isFinite(value)) {
    return `${name} must be a number ${describe(range)} (got ${repr(text)})`;
  }
  if (whole && !Number.isInteger(value)) {
    return `${name} must be a whole number ${describe(range)} (got ${g(value)})`;
  }
  if (value < range.minimum || value > range.maximum) {
    return `${name} must be ${describe(range)} (got ${g(value)})`;
  }
  return null;
}

/** Cross-field rule of the gait: double stance (2·td) must be shorter than a step. */
export function gaitProblems(values) {
  const { t_step_s: tStep, td_s: td } = values;
  if (2 * td >= tStep) {
    return { td_s: `td_s must be less than half of t_step_s, ${g(tStep / 2)} s, since double stance lasts 2·td (got ${g(td)})` };
  }
  return {};
}

/** What the therapist sees change live: cadence, walking speed, double support. */
export function derived(values) {
  const { t_step_s: tStep, td_s: td, step_length_m: step } = values;
  if (!(tStep > 0)) return null;
  return {
    cadence_steps_per_min: 60 / tStep,
    speed_mps: step / tStep,
    double_support_percent: (100 * 2 * td) / tStep,
    stride_s: 2 * tStep,
  };
}
