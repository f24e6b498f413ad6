// Small jobs and points shaped like the API's, for the unit tests.

export function job(id, method, extra = {}) {
  return { id, method, task: "HILL", state: "running", budget: 100, evaluations: 0, gamma0: 0, gamma_target: 30,
    gamma_unit: "deg", gamma_reached: null, stop_reason: null, final: null, ...extra };
}

export function point(seq, gamma, evaluations, kind = "advance") {
  return { seq, gamma, evaluations, kind, f: 0.1, theta: { a: gamma / 10, b: -gamma }, terms: {}, simulations: evaluations, wall_s: seq };
}
