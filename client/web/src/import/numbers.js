// Numbers exactly as the C++ client reads and prints them, so that the page
// uploads the same bits and reports the same text as `relight upload`:
//
//   - fromChars: std::from_chars (libstdc++ 12), the C++ client's check of a
//     whole token or field (locale-independent, correctly rounded);
//   - tinyobjReal: tinyobjloader 2.0.0rc10's tryParseDouble, which gives the
//     OBJ positions and the MTL colours their values. It is *not* correctly
//     rounded (it sums digit * 10^-k in double, then scales by 5^e and 2^e),
//     so a correctly rounded parse would send different floats now and then
//     and the server's content hash (the scene id) would differ;
//   - formatG9: printf("%.9g"), the C++ client's Num() in messages.

const FLT_MAX = 3.4028234663852886e38;
export { FLT_MAX };

const isDigit = (c) => c >= 48 && c <= 57; // a char code

// ---------------------------------------------------------------------------
// Exact binary <-> decimal helpers (BigInt): used to reproduce glibc's pow()
// for the integer powers tinyobjloader takes, and printf's exact rounding.

const scratch = new DataView(new ArrayBuffer(8));

/** A finite, non-zero |x| as m * 2^e with m an integer (BigInt). */
function decompose(x) {
  scratch.setFloat64(0, Math.abs(x));
  const bits = scratch.getBigUint64(0);
  const biased = Number(bits >> 52n);
  const fraction = bits & ((1n << 52n) - 1n);
  return biased === 0 ? [fraction, -1074] : [fraction | (1n << 52n), biased - 1075];
}

const bitLength = (n) => n.toString(2).length;

/** num / den (positive BigInts) rounded to the nearest double, ties to even. */
function ratioToDouble(num, den) {
  // k = floor(log2(num / den)).
  let k = bitLength(num) - bitLength(den);
  if (k >= 0 ? num < den << BigInt(k) : num << BigInt(-k) < den) k -= 1;
  if (k > 1023) return Infinity;
  // 53 significant bits, fewer for a subnormal result.
  const shift = k < -1022 ? 1074 : 52 - k;
  const n = shift >= 0 ? num << BigInt(shift) : num;
  const d = shift >= 0 ? den : den << BigInt(-shift);
  let q = n / d;
  const r2 = 2n * (n - q * d);
  if (r2 > d || (r2 === d && (q & 1n) === 1n)) q += 1n;
  return ldexp(Number(q), -shift); // q <= 2^53: exact as a Number
}

/**
 * C's ldexp(x, e): x * 2^e with a single rounding (only a subnormal or
 * overflowing result rounds), which x * 2 ** e is not when 2 ** e itself
 * is out of range.
 * @param {number} x
 * @param {number} e an integer
 * @returns {number}
 */
export function ldexp(x, e) {
  if (x === 0 || !Number.isFinite(x)) return x;
  const [m, ex] = decompose(x);
  const sign = x < 0 ? -1 : 1;
  const t = ex + e; // the result is m * 2^t
  const mn = Number(m); // exact: m < 2^53
  if (t > 1023) return sign * Infinity; // m >= 1: at least 2^1024
  if (t >= -1074) return sign * (mn * 2 ** t); // one rounding
  if (t < -1074 - 60) return sign * 0; // below half the least subnormal
  return sign * (mn * 2 ** (t + 60) * 2 ** -60); // the first product is exact
}

// glibc's pow(5, e) and pow(10, -k), which tinyobjloader calls. glibc 2.36's
// pow rounds these correctly for every e in [-1200, 1200] and k in [8, 400]
// (checked exhaustively against exact values on the machine that runs the
// CI's relight; beyond those ranges the results are 0 or inf) except
// pow(5, 210), one ulp above; its FMA-less code path (a CPU without FMA)
// also gives pow(5, 126) one ulp above. V8's Math.pow differs from glibc in
// about 130 of these, so it is not used.
const POW5_GLIBC = new Map([[210, 0x5e68557f31326bbcn]]);
const pow5Cache = new Map();
const pow10Cache = new Map();

function bitsToDouble(bits) {
  scratch.setBigUint64(0, bits);
  return scratch.getFloat64(0);
}

function pow5(e) {
  if (e > 1200) return Infinity;
  if (e < -1200) return 0;
  let v = pow5Cache.get(e);
  if (v === undefined) {
    const glibc = POW5_GLIBC.get(e);
    if (glibc !== undefined) v = bitsToDouble(glibc);
    else v = e >= 0 ? ratioToDouble(5n ** BigInt(e), 1n) : ratioToDouble(1n, 5n ** BigInt(-e));
    pow5Cache.set(e, v);
  }
  return v;
}

function pow10Negative(k) {
  if (k > 400) return 0;
  let v = pow10Cache.get(k);
  if (v === undefined) {
    v = ratioToDouble(1n, 10n ** BigInt(k));
    pow10Cache.set(k, v);
  }
  return v;
}

// tinyobjloader's table for the first decimals (C++ literals: the same
// doubles as these JavaScript literals).
const POW_LUT = [1.0, 0.1, 0.01, 0.001, 0.0001, 0.00001, 0.000001, 0.0000001];

/**
 * tinyobjloader's tryParseDouble over a whole token, step for step in the
 * same double arithmetic: the value tinyobjloader stores for an OBJ `v`
 * coordinate or an MTL `Kd`/`Ke` channel. null where tryParseDouble fails
 * (tinyobjloader then uses 0); for tokens the import's own check accepts,
 * that is only an exponent above 2147483647.
 * @param {string} s
 * @returns {number | null}
 */
export function tinyobjReal(s) {
  const n = s.length;
  if (n === 0) return null;
  let mantissa = 0;
  let exponent = 0; // a C int: wraps as tinyobjloader's does
  let negative = false;
  let i = 0;
  let read = 0;
  let leadingDot = false;
  let c = s.charCodeAt(0);
  if (c === 43 || c === 45) {
    negative = c === 45;
    i += 1;
    if (i !== n && s.charCodeAt(i) === 46) leadingDot = true;
  } else if (c === 46) {
    leadingDot = true;
  } else if (!isDigit(c)) {
    return null;
  }
  let more = i !== n;
  if (!leadingDot) {
    while (more && isDigit(s.charCodeAt(i))) {
      mantissa *= 10;
      mantissa += s.charCodeAt(i) - 48;
      i += 1;
      read += 1;
      more = i !== n;
    }
    if (read === 0) return null;
  }
  if (more) {
    c = s.charCodeAt(i);
    let exponentNext = false;
    if (c === 46) {
      i += 1;
      read = 1;
      more = i !== n;
      while (more && isDigit(s.charCodeAt(i))) {
        mantissa += (s.charCodeAt(i) - 48) * (read < POW_LUT.length ? POW_LUT[read] : pow10Negative(read));
        read += 1;
        i += 1;
        more = i !== n;
      }
      exponentNext = more;
    } else {
      exponentNext = c === 101 || c === 69;
    }
    if (exponentNext && (s.charCodeAt(i) === 101 || s.charCodeAt(i) === 69)) {
      i += 1;
      more = i !== n;
      let expNegative = false;
      c = more ? s.charCodeAt(i) : 0;
      if (more && (c === 43 || c === 45)) {
        expNegative = c === 45;
        i += 1;
      } else if (!isDigit(c)) {
        return null;
      }
      read = 0;
      more = i !== n;
      while (more && isDigit(s.charCodeAt(i))) {
        if (exponent > 214748364) return null;
        exponent = (exponent * 10 + (s.charCodeAt(i) - 48)) | 0;
        i += 1;
        read += 1;
        more = i !== n;
      }
      if (expNegative) exponent = Math.imul(exponent, -1);
      if (read === 0) return null;
    }
  }
  const magnitude = exponent !== 0 ? ldexp(mantissa * pow5(exponent), exponent) : mantissa;
  return (negative ? -1 : 1) * magnitude;
}

// ---------------------------------------------------------------------------
// std::from_chars (chars_format::general).

/**
 * std::from_chars of a whole string, as the C++ client calls it: whether it
 * parses the whole text, and the value.
 *
 * "number": a finite value; "range": a decimal whose value overflows to
 * infinity or underflows to zero (libstdc++ reports result_out_of_range);
 * "special": inf, infinity or nan[(chars)] in any case (a non-finite value);
 * "invalid": anything else, including a valid prefix with text after it
 * ("1e", "3m"), a leading '+' or blank.
 * @param {string} t
 * @returns {{ kind: "number" | "range" | "special" | "invalid", value?: number }}
 */
export function fromChars(t) {
  if (/^-?(?:inf(?:inity)?|nan(?:\([0-9A-Za-z_]*\))?)$/i.test(t)) {
    return { kind: "special", value: /nan/i.test(t) ? NaN : t[0] === "-" ? -Infinity : Infinity };
  }
  const m = /^-?(\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?$/.exec(t);
  if (m === null) return { kind: "invalid" };
  const value = Number(t); // correctly rounded, like from_chars
  if (!Number.isFinite(value) || (value === 0 && /[1-9]/.test(m[1]))) return { kind: "range" };
  return { kind: "number", value };
}

// ---------------------------------------------------------------------------
// printf("%.9g").

/**
 * printf("%.9g", v) as glibc prints it (exact value, rounded half to even;
 * "inf", "-nan": the C++ client's NaNs come from 0 * inf in tinyobjloader,
 * and x86's default NaN is negative).
 * @param {number} v
 * @returns {string}
 */
export function formatG9(v) {
  const precision = 9;
  if (Number.isNaN(v)) return "-nan";
  if (v === Infinity) return "inf";
  if (v === -Infinity) return "-inf";
  const sign = v < 0 || Object.is(v, -0) ? "-" : "";
  if (v === 0) return `${sign}0`;
  // The exact decimal expansion: digits * 10^scale.
  const [m, e] = decompose(v);
  const digits = e >= 0 ? (m << BigInt(e)).toString() : (m * 5n ** BigInt(-e)).toString();
  const scale = Math.min(e, 0);
  let exp10 = digits.length - 1 + scale; // of the leading digit
  let kept = digits.slice(0, precision);
  const dropped = digits.slice(precision);
  if (dropped.length > 0) {
    const first = dropped.charCodeAt(0);
    const tail = /[1-9]/.test(dropped.slice(1));
    const odd = (kept.charCodeAt(kept.length - 1) - 48) % 2 === 1;
    if (first > 53 || (first === 53 && (tail || odd))) {
      kept = (BigInt(kept) + 1n).toString();
      if (kept.length > precision) {
        kept = kept.slice(0, precision);
        exp10 += 1;
      }
    }
  }
  kept = kept.padEnd(precision, "0");
  const stripZeros = (s) => s.replace(/0+$/, "");
  if (exp10 < -4 || exp10 >= precision) {
    const fraction = stripZeros(kept.slice(1));
    const expDigits = String(Math.abs(exp10)).padStart(2, "0");
    return `${sign}${kept[0]}${fraction ? "." + fraction : ""}e${exp10 < 0 ? "-" : "+"}${expDigits}`;
  }
  let whole;
  let fraction;
  if (exp10 >= 0) {
    whole = kept.slice(0, exp10 + 1);
    fraction = kept.slice(exp10 + 1);
  } else {
    whole = "0";
    fraction = "0".repeat(-exp10 - 1) + kept;
  }
  fraction = stripZeros(fraction);
  return `${sign}${whole}${fraction ? "." + fraction : ""}`;
}
