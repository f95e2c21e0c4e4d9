/** A data value for people: at most 4 significant digits and no float noise ("563.2", not
 * "563.2000122070312"); a missing or non-finite value is "?". */
export function round(v: number | null | undefined): string {
  if (v === null || v === undefined || !Number.isFinite(v)) return "?";
  return Number(v.toPrecision(4)).toString();
}
