/* tiltlog report.html: the zoomable time series (uPlot), from the packed series in #tiltlog-data.
 *
 * Each series arrives quantised, delta-coded as int32, in byte planes, deflated and base64'd
 * (tiltlog/render/html_data.py); it is inflated with the browser's DecompressionStream. From the
 * finest level the page gets (every sample, or min/max pairs of `bucket` samples) it builds coarser
 * min/max levels (4x each); at each zoom every plot draws the finest level whose points in view fit
 * its width (MAX_PER_PX points a pixel), so a zoom into a few seconds shows the samples themselves.
 * window.tiltlogPage is the page's state, for a person at the console and for the browser test.
 */
(function () {
  "use strict";
  const MAX_PER_PX = 2;        // points drawn per pixel of width at most
  const FACTOR = 4;            // buckets merged per coarser level
  const page = { logs: [], ready: false, failed: null };
  window.tiltlogPage = page;

  function bytesOf(b64) {
    const bin = atob(b64);
    const out = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) out[i] = bin.charCodeAt(i);
    return out;
  }

  async function inflate(b64) {
    const stream = new Blob([bytesOf(b64)]).stream().pipeThrough(new DecompressionStream("deflate"));
    return new Uint8Array(await new Response(stream).arrayBuffer());
  }

  async function decode(s) {
    const planes = await inflate(s.data);
    const n = planes.length / 4;
    const y = new Float64Array(n);
    let acc = 0;
    for (let i = 0; i < n; i++) {
      // one little-endian int32 from its four planes
      const d = planes[i] | (planes[n + i] << 8) | (planes[2 * n + i] << 16) | (planes[3 * n + i] << 24);
      acc += d;
      y[i] = acc * s.quantum;
    }
    for (const [a, len] of s.nan_runs) y.fill(NaN, a, a + len);
    return y;
  }

  // min/max of each group of `group` values (in time order), the earlier first; a NaN in a group: NaN, NaN
  function coarser(v, group) {
    const nb = Math.ceil(v.length / group);
    const out = new Float64Array(2 * nb);
    for (let b = 0; b < nb; b++) {
      const i0 = b * group, i1 = Math.min(v.length, i0 + group);
      let lo = Infinity, hi = -Infinity, ilo = i0, ihi = i0, nan = false;
      for (let i = i0; i < i1; i++) {
        const x = v[i];
        if (x !== x) { nan = true; break; }
        if (x < lo) { lo = x; ilo = i; }
        if (x > hi) { hi = x; ihi = i; }
      }
      if (nan) { out[2 * b] = NaN; out[2 * b + 1] = NaN; }
      else if (ilo <= ihi) { out[2 * b] = lo; out[2 * b + 1] = hi; }
      else { out[2 * b] = hi; out[2 * b + 1] = lo; }
    }
    return out;
  }

  // levels[k] = {bucket, step_s, values: {key: Float64Array}}: value j lies at t0 + j * step_s
  function buildLevels(log, finest) {
    const levels = [];
    const first = log.bucket === 1
      ? { bucket: 1, step_s: log.dt_s, values: finest }
      : { bucket: log.bucket, step_s: log.bucket * log.dt_s / 2, values: finest };
    levels.push(first);
    let cur = first;
    while (Object.values(cur.values)[0].length > 4000) {
      const group = cur.bucket === 1 ? FACTOR : 2 * FACTOR;
      const bucket = cur.bucket * FACTOR;
      const values = {};
      for (const k in cur.values) values[k] = coarser(cur.values[k], group);
      cur = { bucket: bucket, step_s: bucket * log.dt_s / 2, values: values };
      levels.push(cur);
    }
    return levels;
  }

  function pickLevel(levels, x0, x1, widthPx) {
    const budget = Math.max(400, MAX_PER_PX * widthPx);
    for (const L of levels) if ((x1 - x0) / L.step_s <= budget) return L;
    return levels[levels.length - 1];
  }

  function sliceFor(log, L, keys, x0, x1) {
    const n = Object.values(L.values)[0].length;
    const i0 = Math.max(0, Math.floor((x0 - log.t0_s) / L.step_s) - 1);
    const i1 = Math.min(n, Math.ceil((x1 - log.t0_s) / L.step_s) + 2);
    const xs = new Float64Array(Math.max(0, i1 - i0));
    for (let j = i0; j < i1; j++) xs[j - i0] = log.t0_s + j * L.step_s;
    const data = [xs];
    for (const k of keys) {
      const v = L.values[k];
      const ys = new Array(i1 - i0);
      for (let j = i0; j < i1; j++) { const y = v[j]; ys[j - i0] = y === y ? y : null; }
      data.push(ys);
    }
    return { data: data, i0: i0 };
  }

  function warmUp(window_s) {
    return function (u) {
      const ctx = u.ctx;
      const x0 = u.valToPos(u.scales.x.min, "x", true), x1 = u.valToPos(Math.min(window_s[0], u.scales.x.max), "x", true);
      if (x1 <= x0) return;
      ctx.save();
      ctx.fillStyle = "rgba(0,0,0,0.08)";
      ctx.fillRect(x0, u.bbox.top, x1 - x0, u.bbox.height);
      ctx.restore();
    };
  }

  function controls(entry, el) {
    const mk = (text, title, fn) => {
      const b = document.createElement("button");
      b.textContent = text; b.title = title; b.addEventListener("click", fn); el.appendChild(b); return b;
    };
    const span = () => entry.view.slice();
    mk("whole log", "show the whole log", () => entry.zoom(entry.t_min, entry.t_max));
    mk("\u25c0", "pan left", () => { const [a, b] = span(); const d = 0.5 * (b - a); entry.zoom(a - d, b - d); });
    mk("\u25b6", "pan right", () => { const [a, b] = span(); const d = 0.5 * (b - a); entry.zoom(a + d, b + d); });
    mk("zoom in", "zoom in around the centre", () => { const [a, b] = span(); const c = (a + b) / 2, h = (b - a) / 4; entry.zoom(c - h, c + h); });
    mk("zoom out", "zoom out around the centre", () => { const [a, b] = span(); const c = (a + b) / 2, h = (b - a); entry.zoom(c - h, c + h); });
    const from = document.createElement("input"), to = document.createElement("input");
    for (const [inp, ph] of [[from, "from [s]"], [to, "to [s]"]]) { inp.type = "number"; inp.step = "any"; inp.placeholder = ph; inp.size = 8; el.appendChild(inp); }
    mk("go", "show this span", () => { const a = parseFloat(from.value), b = parseFloat(to.value); if (b > a) entry.zoom(a, b); });
    const res = document.createElement("span");
    res.className = "resolution"; el.appendChild(res);
    entry.resolutionEl = res;
  }

  async function setUp(section, log) {
    const finest = {};
    for (const s of log.series) if (s.data !== null) finest[s.key] = await decode(s);
    for (const s of log.series) if (s.data === null && s.derive) {
      const a = finest[s.derive[0]], b = finest[s.derive[1]];
      const d = new Float64Array(a.length);
      for (let i = 0; i < a.length; i++) d[i] = a[i] - b[i];
      finest[s.key] = d;
    }
    const levels = buildLevels(log, finest);
    const t_min = log.t0_s, t_max = log.t0_s + (log.n_samples - 1) * log.dt_s;
    const entry = { log: log, levels: levels, plots: [], keys: [], t_min: t_min, t_max: t_max, shown: [] };
    const plotsEl = section.querySelector(".plots");
    controls(entry, section.querySelector(".controls"));
    const width = Math.max(400, plotsEl.clientWidth || 900);
    entry.view = [t_min, t_max];
    entry.last = [];
    // plot k drawn for the current view: the finest level that fits, its y range from what is in view
    entry.draw = function (u, k) {
      const [x0, x1] = entry.view;
      const L = pickLevel(levels, x0, x1, u.bbox.width / devicePixelRatio || width);
      const sl = sliceFor(log, L, entry.keys[k], x0, x1);
      entry.shown[k] = { bucket: L.bucket, i0: sl.i0, step_s: L.step_s };
      entry.last[k] = sl.data;
      let lo = Infinity, hi = -Infinity;
      for (let s = 1; s < sl.data.length; s++) {
        if (!u.series[s].show) continue;
        const ys = sl.data[s], xs = sl.data[0];
        for (let j = 0; j < ys.length; j++) {
          const y = ys[j];
          if (y === null || xs[j] < x0 || xs[j] > x1) continue;
          if (y < lo) lo = y;
          if (y > hi) hi = y;
        }
      }
      u.batch(function () {
        u.setData(sl.data, false);
        u.setScale("x", { min: x0, max: x1 });
        if (lo <= hi) {
          const pad = 0.06 * (hi - lo || Math.abs(hi) || 1);
          u.setScale("y", { min: lo - pad, max: hi + pad });
        }
      });
      if (k === 0 && entry.resolutionEl) {
        entry.resolutionEl.textContent = L.bucket === 1
          ? "showing every sample (" + (1e3 * log.dt_s).toPrecision(3) + " ms apart)"
          : "showing the min/max of " + L.bucket + " samples (" + (1e3 * L.bucket * log.dt_s).toPrecision(3) + " ms): zoom in for finer";
      }
    };
    entry.zoom = function (a, b) {
      const span = Math.min(b - a, t_max - t_min);
      if (!(span > 0)) return;
      if (a < t_min) { a = t_min; b = a + span; }
      if (b > t_max) { b = t_max; a = b - span; }
      entry.view = [a, b];
      entry.plots.forEach((u, k) => entry.draw(u, k));
    };
    // a scale set by uPlot itself (a drag across a plot): every plot follows; ours (same as the view) are left
    const followScale = function (u, key) {
      if (key !== "x") return;
      const s = u.scales.x, [a, b] = entry.view, eps = 1e-9 * (b - a + 1);
      if (s.min == null || s.max == null) return;
      if (Math.abs(s.min - a) > eps || Math.abs(s.max - b) > eps) entry.zoom(s.min, s.max);
    };
    log.panels.forEach(function ([panel, title], k) {
      const series = log.series.filter(s => s.panel === panel);
      entry.keys.push(series.map(s => s.key));
      const div = document.createElement("div");
      div.className = "plot";
      plotsEl.appendChild(div);
      const opts = {
        title: title, width: width, height: panel === "angle" ? 320 : 240,
        scales: { x: { time: false, auto: false, min: t_min, max: t_max }, y: { auto: false } },
        series: [{ label: "time [s]", value: (u, v) => v == null ? "-" : v.toFixed(3) }].concat(series.map(s => ({
          label: s.label, stroke: s.color, width: s.width, dash: s.dash.length ? s.dash : undefined, show: s.shown,
          spanGaps: false, points: { show: false }, value: (u, v) => v == null ? "-" : v.toFixed(4),
        }))),
        axes: [{ label: "time [s]" }, { label: panel === "bias" ? "gyro bias [deg/s]" : (panel === "error" ? "error [deg]" : "angle [deg]"), size: 60 }],
        cursor: { drag: { x: true, y: false, setScale: true }, sync: { key: "tiltlog-log-" + section.dataset.log } },
        hooks: {
          setScale: [followScale],
          setSeries: [function (u) { const k = entry.plots.indexOf(u); if (k >= 0) entry.draw(u, k); }],
          drawClear: [warmUp(log.window_s)],
        },
      };
      const first = sliceFor(log, pickLevel(levels, t_min, t_max, width), entry.keys[k], t_min, t_max);
      const u = new uPlot(opts, first.data, div);
      entry.plots.push(u);
      u.over.addEventListener("wheel", function (ev) {
        ev.preventDefault();
        const s = u.scales.x, span = s.max - s.min;
        if (ev.shiftKey || Math.abs(ev.deltaX) > Math.abs(ev.deltaY)) {
          const d = (ev.shiftKey ? ev.deltaY : ev.deltaX) > 0 ? 0.2 * span : -0.2 * span;
          entry.zoom(s.min + d, s.max + d);
        } else {
          const at = u.posToVal(ev.offsetX, "x"), f = ev.deltaY > 0 ? 1.25 : 0.8;
          entry.zoom(at - (at - s.min) * f, at + (s.max - at) * f);
        }
      }, { passive: false });
      u.over.addEventListener("dblclick", () => entry.zoom(t_min, t_max));
    });
    entry.plots.forEach((u, k) => entry.draw(u, k));
    window.addEventListener("resize", () => {
      const w = Math.max(400, plotsEl.clientWidth || width);
      entry.plots.forEach((u, k) => { u.setSize({ width: w, height: u.height }); entry.draw(u, k); });
    });
    return entry;
  }

  /** The samples plot k of log i draws now: {bucket, x, series: {key: values}} (null: NaN). */
  page.shown = function (i, k) {
    const e = page.logs[i], data = e.last[k];
    const out = { bucket: e.shown[k].bucket, view: e.view.slice(), x: Array.from(data[0]), series: {} };
    e.keys[k].forEach((key, s) => { out.series[key] = Array.from(data[s + 1]); });
    return out;
  };
  page.zoom = function (i, a, b) { page.logs[i].zoom(a, b); };

  async function main() {
    const data = JSON.parse(document.getElementById("tiltlog-data").textContent);
    const sections = document.querySelectorAll("section.zoom");
    for (const section of sections) {
      const log = data.logs[Number(section.dataset.log)];
      page.logs[Number(section.dataset.log)] = await setUp(section, log);
    }
    page.ready = true;
  }

  main().catch(function (err) {
    page.failed = String(err && err.stack || err);
    console.error("tiltlog report: the zoomable plots could not be drawn: " + page.failed);
    for (const el of document.querySelectorAll("section.zoom .plots")) {
      el.textContent = "The zoomable plots could not be drawn in this browser (" + err + "); the figures below show the log.";
    }
  });
})();
