// Pages of a list answer ({data, count, limit, offset}: GET /api/jobs, /api/experiments) and the
// runs page's filters as they go into the hash and the API's query. Pure: unit-tested.

export const FILTERS = ["state", "task", "method", "character"];
export const PAGE_SIZE = 50;

/** The filters named in a route's params (unknown keys dropped, missing ones ""). */
export function filtersOf(params = {}) {
  return Object.fromEntries(FILTERS.map((k) => [k, typeof params[k] === "string" ? params[k] : ""]));
}

/** A page offset from the hash: a non-negative multiple of `limit`, else 0. */
export function offsetOf(params = {}, limit = PAGE_SIZE) {
  const n = Number(params.offset);
  return Number.isSafeInteger(n) && n > 0 ? n - (n % limit) : 0;
}

/** Where an answer sits in its list: 1-based `from`..`to` of `count`, the offsets of the previous
 * and next pages (null at either end) and a line for the pager. */
export function pageOf({ data = [], count = 0, limit = PAGE_SIZE, offset = 0 } = {}) {
  const shown = data.length;
  const from = shown ? offset + 1 : 0;
  const to = offset + shown;
  const prev = offset > 0 ? Math.max(0, Math.min(offset - limit, lastOffset(count, limit))) : null;
  const next = to < count && shown > 0 ? offset + limit : null;
  let text;
  if (count === 0) text = "none";
  else if (shown === 0) text = `none on this page; ${count} in all`;
  else text = `${from}–${to} of ${count}`;
  return { from, to, count, prev, next, text };
}

/** The offset of the last page of `count` items (0 for none). */
export function lastOffset(count, limit = PAGE_SIZE) {
  return count > 0 ? Math.floor((count - 1) / limit) * limit : 0;
}
