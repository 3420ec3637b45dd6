/*
 * mrcussp dashboard: vanilla JavaScript, no framework, no build step, no external resource.
 *
 * Data: GET /domains and /domains/{name}?layers=true (grid, cost layers, landmarks, starts,
 * goals), GET /missions[/{id}], POST /missions, the server-sent events of
 * /missions/{id}/events (live) and /missions/{id}/replay (finished missions).
 *
 * Rendering: two stacked canvases. #map-base holds the grid, the selected cost layer and
 * the landmarks, rendered to an offscreen canvas and copied over only when they change.
 * #map-live is redrawn in requestAnimationFrame: a second offscreen canvas with the goals,
 * the planned paths and the replay trails (rebuilt when a plan arrives), then the robots.
 * Server-sent events are only queued by their listeners; poses are coalesced per robot
 * and everything is applied once per animation frame, so 35 robots publishing at 10 Hz
 * cost one batch per frame. Robots glide between two poses (linear interpolation).
 *
 * For tests, window.__dashboard exposes the state, the drawn robot positions and frame
 * timings; #app carries data-mission, data-mode, data-status, data-entropy, data-inferred.
 */
"use strict";

(() => {
  const TERMINAL = new Set(["completed", "undetermined", "failed", "cancelled"]);
  const EVENT_TYPES = [
    "status", "plan", "observation", "belief", "collapsed", "deviation", "robot_lost",
    "robot_readmitted", "sense_skipped", "undetermined", "resumed", "pose",
    "speculation", "speculation_used", "speculation_dropped", "fault", "plan_refused",
    "decided", // noisy missions (issue 15): the most probable context reached 1 - delta
    "progress", // anytime stage 2 (issue 16): best total, lower bound and gap so far
  ];
  const REPLAY_STEPS_PER_SECOND = 5;
  const LIST_REFRESH_MS = 4000;
  const PERF_WINDOW = 600;

  const enc = encodeURIComponent;
  const api = {
    domains: () => `/domains`,
    domain: (name) => `/domains/${enc(name)}?layers=true`,
    missions: () => `/missions`,
    mission: (id) => `/missions/${enc(id)}`,
    events: (id) => `/missions/${enc(id)}/events`,
    replay: (id) => `/missions/${enc(id)}/replay`,
    missionDomain: (id) => `/dashboard/api/missions/${enc(id)}/domain`,
  };

  const $ = (id) => document.getElementById(id);
  const ui = {
    app: $("app"),
    select: $("mission-select"),
    refresh: $("refresh"),
    startForm: $("start-form"),
    startDomain: $("start-domain"),
    startRobots: $("start-robots"),
    startAlgorithm: $("start-algorithm"),
    startContext: $("start-context"),
    startId: $("start-id"),
    startError: $("start-error"),
    loginForm: $("login-form"),
    loginToken: $("login-token"),
    loginError: $("login-error"),
    logout: $("logout"),
    startDetails: $("start"),
    title: $("mission-title"),
    layer: $("layer-select"),
    wrap: $("map-wrap"),
    base: $("map-base"),
    live: $("map-live"),
    empty: $("map-empty"),
    replay: $("replay"),
    play: $("play"),
    slider: $("replay-slider"),
    replayStep: $("replay-step"),
    status: $("f-status"),
    phase: $("f-phase"),
    step: $("f-step"),
    robots: $("f-robots"),
    detail: $("f-detail"),
    belief: $("belief"),
    entropy: $("entropy"),
    bits: $("entropy-bits"),
    readings: $("readings"),
    inferred: $("inferred"),
    log: $("log"),
  };

  // -- global state --------------------------------------------------------------------------
  const G = {
    summaries: new Map(), // domain name -> DomainSummary
    details: new Map(), // domain name -> Promise<DomainDetail>
    token: 0, // bumped on every mission switch: stale async results are dropped
    es: null, // the EventSource of the live mission
    geo: null, // {cs, dpr, W, H}
    drawn: {}, // robot id -> [px, py] where it was last drawn (CSS pixels)
    perf: { work: [], intervals: [], frames: 0, lastFrame: 0, events: 0 },
  };
  let M = null; // the mission on screen (see newView)

  // -- helpers -------------------------------------------------------------------------------
  async function getJSON(url, init) {
    const resp = await fetch(url, { headers: { Accept: "application/json" }, ...init });
    const text = await resp.text();
    let body = null;
    try {
      body = text ? JSON.parse(text) : null;
    } catch (_) {
      body = null;
    }
    if (resp.status === 401) showLogin(true); // the session expired: ask for the token again
    if (!resp.ok) {
      const msg = body && body.message ? body.message : `${resp.status} ${resp.statusText}`;
      const err = new Error(msg);
      err.status = resp.status;
      throw err;
    }
    return body;
  }

  /** A domain with its layers, by name, cached; ``url`` fetches it (default /domains/{name}). */
  function domainDetail(name, url) {
    if (!G.details.has(name)) {
      const p = getJSON(url || api.domain(name));
      p.catch(() => G.details.delete(name));
      G.details.set(name, p);
    }
    return G.details.get(name);
  }

  const clamp = (v, lo, hi) => Math.max(lo, Math.min(hi, v));
  const colorOf = (i) => `hsl(${(i * 137.508 + 210) % 360}, 68%, 44%)`;
  const h0Of = (probs) => Math.max(0, Object.values(probs).filter((p) => p > 1e-12).length - 1);

  // -- noise: begin (pure functions, no DOM: tests/test_dashboard_noise.py runs them in node) --
  /** Shannon entropy in bits of a belief {context: weight} (renormalised; 0 once collapsed). */
  function shannonBits(probs) {
    const ws = Object.values(probs || {}).filter((p) => p > 0);
    const total = ws.reduce((a, b) => a + b, 0);
    if (!(total > 0)) return 0;
    const h = -ws.reduce((a, w) => a + (w / total) * Math.log2(w / total), 0);
    return h > 0 ? h : 0;
  }

  /** A reading as a comparable key: a member name, or its contexts in any order. */
  const readingKey = (r) => (Array.isArray(r) ? [...r].map(String).sort().join(",") : String(r));
  const readingText = (r) => (Array.isArray(r) ? `{${r.join(", ")}}` : String(r));

  /**
   * Each team robot's reading of an observation event, and whether it disagrees with the
   * team's observation. `readings` is an array aligned with `robots`, or {robot: reading};
   * a reading is a member name or its contexts. Without readings (noise-free): [].
   */
  function readingsOf(d) {
    const rs = d && d.readings;
    if (!rs) return [];
    const robots = d.robots || [];
    const pairs = Array.isArray(rs)
      ? rs.map((r, i) => [robots[i] ?? `#${i}`, r])
      : Object.entries(rs);
    const team = readingKey(d.observation);
    return pairs.map(([robot, r]) => ({
      robot: String(robot),
      reading: readingText(r),
      disagrees: readingKey(r) !== team,
    }));
  }

  /** The log line of an observation event: the readings that disagree are named. */
  function observationText(d) {
    const n = (d.robots || []).length;
    const head = `${d.landmark} sensed${n ? ` by ${n}` : ""}: ${readingText(d.observation)}`;
    const off = readingsOf(d).filter((r) => r.disagrees);
    if (!d.readings) return head;
    if (!off.length) return `${head} (all readings agree)`;
    return `${head}; ${off.map((r) => `${r.robot} read ${r.reading}`).join(", ")} (disagrees with the team)`;
  }
  // -- noise: end --

  function percentile(xs, q) {
    if (!xs.length) return 0;
    const s = [...xs].sort((a, b) => a - b);
    return s[Math.min(s.length - 1, Math.floor(q * s.length))];
  }

  function el(tag, cls, text) {
    const e = document.createElement(tag);
    if (cls) e.className = cls;
    if (text !== undefined) e.textContent = text;
    return e;
  }

  // -- the mission view ----------------------------------------------------------------------
  function newView(id, dom, mode) {
    return {
      id,
      dom,
      mode, // "live" | "replay"
      info: null,
      robots: new Map(), // id -> robot (see addRobot)
      plan: null,
      observed: new Set(),
      belief: { ...dom.prior },
      entropy: h0Of(dom.prior),
      bits: shannonBits(dom.prior),
      h0: h0Of(dom.prior),
      history: [{ step: 0, entropy: h0Of(dom.prior), bits: shannonBits(dom.prior) }],
      readings: null, // the last observation's readings (noisy landmarks), see readingsOf
      inferred: null,
      order: null,
      undetermined: false,
      status: "pending",
      detail: null,
      phase: "waiting",
      step: 0,
      queue: [], // discrete events, in order
      poses: new Map(), // robot -> latest pose not yet applied
      log: [],
      layer: defaultLayer(dom),
      replay: null,
      rt: 0,
      playing: false,
      dirty: { base: true, overlay: true, live: true, ui: true, chart: true },
    };
  }

  function addRobot(view, id, index, cell, goal) {
    const [x, y] = cell;
    view.robots.set(id, {
      id, index, color: colorOf(index), goal, alive: true,
      x, y, fx: x, fy: y, tx: x, ty: y, t0: 0, dur: 1, heading: 0, lastPose: 0,
    });
  }

  function defaultLayer(dom) {
    const i = dom.objectives.findIndex((o) => layerRange(dom, o)[1] > layerRange(dom, o)[0]);
    return i;
  }

  function layerRange(dom, obj) {
    if (!obj.layer) return [1, 1];
    let lo = Infinity;
    let hi = -Infinity;
    for (let y = 0; y < dom.height; y++) {
      for (let x = 0; x < dom.width; x++) {
        if (dom.grid[y][x] === "@") continue;
        const v = obj.layer[y][x];
        if (v < lo) lo = v;
        if (v > hi) hi = v;
      }
    }
    return lo === Infinity ? [0, 0] : [lo, hi];
  }

  async function selectMission(id) {
    const token = ++G.token;
    closeStream();
    if (!id) {
      M = null;
      showEmpty(true);
      renderUI();
      return;
    }
    history.replaceState(null, "", `#mission=${enc(id)}`);
    ui.select.value = id;
    const info = await getJSON(api.mission(id));
    const dom = await domainDetail(info.domain, api.missionDomain(id));
    if (token !== G.token) return;
    const view = newView(id, dom, "live");
    view.info = info;
    view.status = info.status;
    view.phase = info.phase;
    view.detail = info.detail;
    view.step = info.step;
    for (const r of info.robots) {
      addRobot(view, r.id, r.index, r.cell || dom.starts[r.index], r.goal);
      view.robots.get(r.id).alive = r.alive || !TERMINAL.has(info.status);
    }
    setView(view);
    if (TERMINAL.has(info.status)) {
      await loadReplay(token);
    } else {
      openStream(id, token);
    }
  }

  function setView(view) {
    M = view;
    showEmpty(false);
    buildLayerSelect();
    buildBeliefBars();
    ui.replay.hidden = true;
    ui.log.textContent = "";
    layout();
  }

  function showEmpty(empty) {
    ui.empty.hidden = !empty;
    ui.base.hidden = empty;
    ui.live.hidden = empty;
    if (empty) ui.replay.hidden = true;
  }

  // -- live stream ---------------------------------------------------------------------------
  function openStream(id, token) {
    const es = new EventSource(api.events(id));
    G.es = es;
    for (const type of EVENT_TYPES) {
      es.addEventListener(type, (e) => {
        if (token !== G.token) return;
        const data = JSON.parse(e.data);
        // the stream ends after the final status: do not let the EventSource reconnect
        if (type === "status" && TERMINAL.has(data.status)) closeStream();
        enqueue(type, data);
      });
    }
    es.onerror = () => {
      if (token !== G.token || !M || G.es !== es) return;
      logLine(M.step, "stream interrupted, reconnecting…");
    };
  }

  function closeStream() {
    if (G.es) G.es.close();
    G.es = null;
  }

  /** The one entry of every event (the SSE listeners and the load test use it). */
  function enqueue(type, data) {
    if (!M) return;
    G.perf.events++;
    if (type === "pose") M.poses.set(data.robot, data);
    else M.queue.push([type, data]);
  }

  function drain(now) {
    if (M.poses.size) {
      for (const d of M.poses.values()) applyPose(d, now);
      M.poses.clear();
    }
    if (!M.queue.length) return;
    const batch = M.queue;
    M.queue = [];
    for (const [type, data] of batch) applyEvent(type, data);
  }

  function applyPose(d, now) {
    const r = M.robots.get(d.robot);
    if (!r || M.mode !== "live") return;
    const gap = r.lastPose ? now - r.lastPose : 500;
    r.lastPose = now;
    r.fx = r.x;
    r.fy = r.y;
    r.tx = d.x;
    r.ty = d.y;
    r.t0 = now;
    r.dur = clamp(gap, 50, 1000);
    r.heading = d.heading;
    if (d.step > M.step) {
      M.step = d.step;
      M.dirty.ui = true;
      M.dirty.chart = true;
    }
  }

  function applyEvent(type, d) {
    const step = d.step ?? d.start_step ?? M.step;
    switch (type) {
      case "status":
        M.status = d.status;
        M.detail = d.detail;
        if (d.status === "running" && M.phase === "waiting") M.phase = "inference";
        logLine(step, `status ${d.status}${d.detail ? `: ${d.detail}` : ""}`);
        if (TERMINAL.has(d.status) && M.mode === "live") {
          M.phase = "done";
          closeStream();
          loadReplay(G.token);
          refreshMissions();
        }
        break;
      case "plan": {
        M.plan = d;
        M.phase = d.phase;
        M.step = Math.max(M.step, d.start_step);
        M.dirty.overlay = true;
        const to = d.teams.map((t) => t.landmark).join(", ");
        logLine(step, `plan ${d.plan_id} (${d.phase}) for ${d.robots.length} robots${to ? ` → ${to}` : ""}`);
        break;
      }
      case "observation":
        M.observed.add(d.landmark);
        M.dirty.base = true;
        if (d.readings) M.readings = { landmark: d.landmark, step, list: readingsOf(d) };
        logLine(step, observationText(d));
        break;
      case "belief":
        M.belief = d.belief;
        M.entropy = d.entropy;
        M.bits = shannonBits(d.belief);
        M.history.push({ step: d.step, entropy: d.entropy, bits: M.bits });
        M.dirty.chart = true;
        logLine(step, `belief H = ${d.entropy} (${M.bits.toFixed(2)} bits)${d.cause ? ` after ${d.cause}` : ""}`);
        break;
      case "collapsed":
        M.inferred = d.context;
        M.order = d.order;
        logLine(step, `collapsed on ${d.context}`);
        break;
      case "decided": {
        M.inferred = d.context;
        M.order = d.order || null;
        const p = d.error_probability;
        logLine(step, `decided on ${d.context}${p != null ? ` (error probability ${Number(p).toFixed(3)})` : ""}`);
        break;
      }
      case "progress":
        logLine(step, progressText(d));
        break;
      case "undetermined":
        M.undetermined = true;
        M.inferred = d.context;
        logLine(step, `undetermined (${d.reason}); most likely ${d.context}`);
        break;
      case "deviation":
        logLine(step, `slip: ${d.robots.join(", ")} (replanning)`);
        break;
      case "robot_lost": {
        const r = M.robots.get(d.robot);
        if (r) r.alive = false;
        M.dirty.live = true;
        logLine(step, `${d.robot} lost: ${d.reason}`);
        break;
      }
      case "robot_readmitted": {
        const r = M.robots.get(d.robot);
        if (r) r.alive = true;
        M.dirty.live = true;
        logLine(step, `${d.robot} readmitted`);
        break;
      }
      case "sense_skipped":
        logLine(step, `${d.landmark} not sensed: ${d.reason}`);
        break;
      case "resumed":
        logLine(step, `resumed after a service restart (${d.phase})`);
        break;
      case "fault":
      case "plan_refused":
        logLine(step, `${d.robot} ${type.replace(/_/g, " ")} (plan ${d.plan_id}): ${d.reason}`);
        break;
      default:
        logLine(step, type.replace(/_/g, " "));
    }
    M.dirty.ui = true;
  }

  function logLine(step, text) {
    if (!M) return;
    M.log.unshift(`step ${step}: ${text}`);
    if (M.log.length > 80) M.log.length = 80;
    M.dirty.log = true;
  }

  // -- replay --------------------------------------------------------------------------------
  async function loadReplay(token) {
    let rep;
    try {
      rep = await getJSON(api.replay(M.id));
    } catch (err) {
      if (M) logLine(M.step, `replay unavailable: ${err.message}`);
      return;
    }
    if (token !== G.token || !M) return;
    buildReplay(rep);
  }

  function buildReplay(rep) {
    const info = rep.mission;
    const view = M;
    view.mode = "replay";
    view.info = info;
    view.status = info.status;
    view.detail = info.detail;
    view.phase = info.phase;
    const traj = rep.trajectories;
    let T = 0;
    for (const t of Object.values(traj)) T = Math.max(T, t.length - 1);
    const beliefs = [{ step: 0, belief: { ...view.dom.prior }, entropy: view.h0, bits: shannonBits(view.dom.prior) }];
    const plans = [];
    const observations = [];
    let collapse = null;
    for (const ev of rep.events) {
      const d = ev.data;
      if (ev.type === "belief") beliefs.push({ step: d.step, belief: d.belief, entropy: d.entropy, bits: shannonBits(d.belief) });
      else if (ev.type === "plan") plans.push(d);
      else if (ev.type === "observation") observations.push(d);
      else if (ev.type === "collapsed" || ev.type === "decided" || ev.type === "undetermined") collapse = { ...d, kind: ev.type };
    }
    plans.sort((a, b) => a.start_step - b.start_step);
    view.replay = { T, traj, beliefs, plans, observations, collapse, stage2: rep.stage2_start, at: -1 };
    view.history = beliefs.map((b) => ({ step: b.step, entropy: b.entropy, bits: b.bits }));
    if (!view.log.length) {
      for (const ev of rep.events) applyLogOnly(ev);
    }
    for (const r of info.robots) {
      if (!view.robots.has(r.id)) addRobot(view, r.id, r.index, view.dom.starts[r.index], r.goal);
      view.robots.get(r.id).alive = r.alive;
    }
    ui.slider.max = String(T);
    ui.slider.value = String(T);
    ui.replay.hidden = false;
    view.rt = T;
    view.playing = false;
    applyReplayAt(T);
    view.dirty.ui = true;
    view.dirty.chart = true;
    layout();
  }

  function applyLogOnly(ev) {
    const d = ev.data;
    const step = d.step ?? d.start_step ?? 0;
    if (ev.type === "status") logLine(step, `status ${d.status}${d.detail ? `: ${d.detail}` : ""}`);
    else if (ev.type === "observation") logLine(step, observationText(d));
    else if (ev.type === "belief") logLine(step, `belief H = ${d.entropy} (${shannonBits(d.belief).toFixed(2)} bits)`);
    else if (ev.type === "collapsed") logLine(step, `collapsed on ${d.context}`);
    else if (ev.type === "decided") logLine(step, `decided on ${d.context}`);
    else if (ev.type === "progress") logLine(step, progressText(d));
    else if (ev.type === "robot_lost") logLine(step, `${d.robot} lost: ${d.reason}`);
    else if (ev.type === "plan") logLine(step, `plan ${d.plan_id} (${d.phase})`);
  }

  function applyReplayAt(t) {
    const R = M.replay;
    t = clamp(t, 0, R.T);
    const i = Math.floor(t);
    const f = t - i;
    for (const r of M.robots.values()) {
      const tr = R.traj[r.id];
      if (!tr || !tr.length) continue;
      const a = tr[Math.min(i, tr.length - 1)];
      const b = tr[Math.min(i + 1, tr.length - 1)];
      r.x = a[0] + (b[0] - a[0]) * f;
      r.y = a[1] + (b[1] - a[1]) * f;
      if (b[0] !== a[0] || b[1] !== a[1]) r.heading = Math.atan2(b[1] - a[1], b[0] - a[0]);
      r.tx = r.x;
      r.ty = r.y;
      r.t0 = 0;
    }
    M.dirty.live = true;
    if (i === R.at) return;
    R.at = i;
    let b = R.beliefs[0];
    for (const x of R.beliefs) if (x.step <= i) b = x;
    M.belief = b.belief;
    M.entropy = b.entropy;
    M.bits = b.bits;
    let last = null;
    for (const o of R.observations) if (o.step <= i && o.readings) last = o;
    M.readings = last ? { landmark: last.landmark, step: last.step, list: readingsOf(last) } : null;
    const observed = new Set(R.observations.filter((o) => o.step <= i).map((o) => o.landmark));
    if (observed.size !== M.observed.size) M.dirty.base = true;
    M.observed = observed;
    const c = R.collapse && R.collapse.step <= i ? R.collapse : null;
    M.inferred = c ? c.context : null;
    M.order = c && c.order ? c.order : null;
    M.undetermined = !!(c && c.kind === "undetermined");
    let plan = null;
    for (const p of R.plans) if (p.start_step <= i) plan = p;
    M.plan = plan;
    M.step = i;
    M.dirty.overlay = true;
    M.dirty.ui = true;
    M.dirty.chart = true;
    ui.slider.value = String(i);
    ui.replayStep.textContent = `step ${i} / ${R.T}`;
  }

  // -- layout and static layers ----------------------------------------------------------------
  function layout() {
    if (!M) return;
    const dom = M.dom;
    const dpr = window.devicePixelRatio || 1;
    const w = ui.wrap.clientWidth;
    const h = ui.wrap.clientHeight;
    const cs = Math.max(2, Math.floor(Math.min(w / dom.width, h / dom.height)));
    const W = cs * dom.width;
    const H = cs * dom.height;
    const left = Math.max(0, Math.floor((w - W) / 2));
    const top = Math.max(0, Math.floor((h - H) / 2));
    for (const c of [ui.base, ui.live]) {
      c.width = Math.round(W * dpr);
      c.height = Math.round(H * dpr);
      c.style.width = `${W}px`;
      c.style.height = `${H}px`;
      c.style.left = `${left}px`;
      c.style.top = `${top}px`;
    }
    G.geo = { cs, dpr, W, H };
    M.dirty.base = M.dirty.overlay = M.dirty.live = M.dirty.chart = true;
  }

  function offscreen() {
    const { W, H, dpr } = G.geo;
    const c = document.createElement("canvas");
    c.width = Math.round(W * dpr);
    c.height = Math.round(H * dpr);
    const ctx = c.getContext("2d");
    ctx.scale(dpr, dpr);
    return [c, ctx];
  }

  function renderBase() {
    const dom = M.dom;
    const { cs, W, H } = G.geo;
    const [off, ctx] = offscreen();
    // the grid and the cost layer at one pixel per cell, scaled up without smoothing
    const cells = document.createElement("canvas");
    cells.width = dom.width;
    cells.height = dom.height;
    const cctx = cells.getContext("2d");
    const img = cctx.createImageData(dom.width, dom.height);
    const obj = M.layer >= 0 ? dom.objectives[M.layer] : null;
    const [lo, hi] = obj ? layerRange(dom, obj) : [0, 0];
    const free = [251, 251, 252];
    const blocked = [50, 58, 72];
    for (let y = 0; y < dom.height; y++) {
      const row = dom.grid[y];
      for (let x = 0; x < dom.width; x++) {
        const k = 4 * (y * dom.width + x);
        let rgb = free;
        if (row[x] === "@") {
          rgb = blocked;
        } else if (obj && obj.layer && hi > lo) {
          const v = (obj.layer[y][x] - lo) / (hi - lo);
          if (v > 0) {
            const a = 0.18 + 0.62 * v;
            const heat = [255 - 45 * v, 170 - 120 * v, 60 - 40 * v];
            rgb = free.map((c, j) => c * (1 - a) + heat[j] * a);
          }
        }
        img.data[k] = rgb[0];
        img.data[k + 1] = rgb[1];
        img.data[k + 2] = rgb[2];
        img.data[k + 3] = 255;
      }
    }
    cctx.putImageData(img, 0, 0);
    ctx.imageSmoothingEnabled = false;
    ctx.drawImage(cells, 0, 0, W, H);
    if (cs >= 8) {
      ctx.strokeStyle = "rgba(30, 40, 60, 0.08)";
      ctx.lineWidth = 1;
      ctx.beginPath();
      for (let x = 0; x <= dom.width; x++) {
        ctx.moveTo(x * cs + 0.5, 0);
        ctx.lineTo(x * cs + 0.5, H);
      }
      for (let y = 0; y <= dom.height; y++) {
        ctx.moveTo(0, y * cs + 0.5);
        ctx.lineTo(W, y * cs + 0.5);
      }
      ctx.stroke();
    }
    // landmarks: their slots (dashed), the landmark cell (diamond), filled once observed
    const purple = "#7b3fc4";
    for (const lm of dom.landmarks) {
      const seen = M.observed.has(lm.name);
      ctx.setLineDash([Math.max(2, cs / 6), Math.max(2, cs / 8)]);
      ctx.lineWidth = Math.max(1, cs / 12);
      ctx.strokeStyle = purple;
      ctx.fillStyle = "rgba(123, 63, 196, 0.16)";
      for (const [sx, sy] of lm.slots) {
        if (seen) ctx.fillRect(sx * cs, sy * cs, cs, cs);
        ctx.strokeRect(sx * cs + 1.5, sy * cs + 1.5, cs - 3, cs - 3);
      }
      ctx.setLineDash([]);
      const [lx, ly] = lm.cell;
      const cx = (lx + 0.5) * cs;
      const cy = (ly + 0.5) * cs;
      const r = Math.max(3, cs * 0.3);
      ctx.beginPath();
      ctx.moveTo(cx, cy - r);
      ctx.lineTo(cx + r, cy);
      ctx.lineTo(cx, cy + r);
      ctx.lineTo(cx - r, cy);
      ctx.closePath();
      ctx.fillStyle = seen ? purple : "#ffffff";
      ctx.fill();
      ctx.strokeStyle = purple;
      ctx.lineWidth = 1.5;
      ctx.stroke();
      if (cs >= 10 && dom.landmarks.length <= 8) {
        const label = `${lm.name} (${lm.configuration} ${lm.team_size})`;
        ctx.font = `${Math.min(12, Math.max(9, cs * 0.45))}px system-ui, sans-serif`;
        ctx.textBaseline = "bottom";
        const tw = ctx.measureText(label).width;
        const fh = Math.min(12, Math.max(9, cs * 0.45));
        ctx.fillStyle = "rgba(255, 255, 255, 0.85)";
        ctx.fillRect(cx + r + 1, cy - 3 - fh, tw + 4, fh + 2);
        ctx.fillStyle = purple;
        ctx.fillText(label, cx + r + 3, cy - 2);
      }
    }
    ctx.strokeStyle = "#9aa3b2";
    ctx.lineWidth = 1;
    ctx.strokeRect(0.5, 0.5, W - 1, H - 1);
    const bctx = ui.base.getContext("2d");
    bctx.clearRect(0, 0, ui.base.width, ui.base.height);
    bctx.drawImage(off, 0, 0);
  }

  function renderOverlay() {
    const { cs } = G.geo;
    const [off, ctx] = offscreen();
    ctx.lineJoin = "round";
    ctx.lineCap = "round";
    // goals
    for (const r of M.robots.values()) {
      if (!r.goal) continue;
      ctx.strokeStyle = r.color;
      ctx.lineWidth = Math.max(1.5, cs / 10);
      const g = Math.max(1, cs * 0.18);
      ctx.strokeRect(r.goal[0] * cs + g, r.goal[1] * cs + g, cs - 2 * g, cs - 2 * g);
    }
    // replay: the trajectories up to the cursor
    if (M.replay) {
      const i = M.replay.at;
      ctx.globalAlpha = 0.35;
      ctx.lineWidth = Math.max(1, cs / 12);
      for (const r of M.robots.values()) {
        const tr = M.replay.traj[r.id];
        if (!tr || tr.length < 2) continue;
        ctx.strokeStyle = r.color;
        ctx.beginPath();
        const n = Math.min(i, tr.length - 1);
        for (let k = 0; k <= n; k++) {
          const px = (tr[k][0] + 0.5) * cs;
          const py = (tr[k][1] + 0.5) * cs;
          if (k === 0) ctx.moveTo(px, py);
          else ctx.lineTo(px, py);
        }
        ctx.stroke();
      }
      ctx.globalAlpha = 1;
    }
    // the plan in flight
    if (M.plan) {
      ctx.globalAlpha = 0.7;
      ctx.lineWidth = Math.max(1.5, cs * 0.13);
      for (const [rid, path] of Object.entries(M.plan.paths)) {
        const r = M.robots.get(rid);
        if (!r || path.length < 2) continue;
        ctx.strokeStyle = r.color;
        ctx.beginPath();
        path.forEach(([x, y], k) => {
          const px = (x + 0.5) * cs;
          const py = (y + 0.5) * cs;
          if (k === 0) ctx.moveTo(px, py);
          else ctx.lineTo(px, py);
        });
        ctx.stroke();
        const [ex, ey] = path[path.length - 1];
        ctx.fillStyle = r.color;
        ctx.beginPath();
        ctx.arc((ex + 0.5) * cs, (ey + 0.5) * cs, Math.max(1.5, cs * 0.1), 0, 2 * Math.PI);
        ctx.fill();
      }
      ctx.globalAlpha = 1;
    }
    M.overlay = off;
  }

  // -- the live layer (every animation frame) ------------------------------------------------
  function updatePositions(now) {
    let moving = false;
    if (M.mode !== "live") return false;
    for (const r of M.robots.values()) {
      if (r.t0 === 0) continue;
      const p = (now - r.t0) / r.dur;
      if (p >= 1) {
        if (r.x !== r.tx || r.y !== r.ty) moving = true;
        r.x = r.tx;
        r.y = r.ty;
        r.t0 = 0;
      } else {
        r.x = r.fx + (r.tx - r.fx) * p;
        r.y = r.fy + (r.ty - r.fy) * p;
        moving = true;
      }
    }
    return moving;
  }

  function drawLive() {
    const { cs, dpr } = G.geo;
    const ctx = ui.live.getContext("2d");
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.clearRect(0, 0, ui.live.width, ui.live.height);
    if (M.overlay) ctx.drawImage(M.overlay, 0, 0);
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    const rad = Math.max(3, cs * 0.36);
    const labels = cs >= 14 && M.robots.size <= 12;
    ctx.font = `${Math.min(11, Math.max(9, cs * 0.4))}px system-ui, sans-serif`;
    ctx.textAlign = "center";
    ctx.textBaseline = "bottom";
    const drawn = {};
    for (const r of M.robots.values()) {
      const px = (r.x + 0.5) * cs;
      const py = (r.y + 0.5) * cs;
      drawn[r.id] = [Math.round(px * 10) / 10, Math.round(py * 10) / 10];
      ctx.globalAlpha = r.alive ? 1 : 0.45;
      ctx.beginPath();
      ctx.arc(px, py, rad, 0, 2 * Math.PI);
      ctx.fillStyle = r.alive ? r.color : "#8a93a3";
      ctx.fill();
      ctx.lineWidth = 1.5;
      ctx.strokeStyle = "#ffffff";
      ctx.stroke();
      ctx.beginPath();
      ctx.moveTo(px, py);
      ctx.lineTo(px + Math.cos(r.heading) * rad, py + Math.sin(r.heading) * rad);
      ctx.strokeStyle = "rgba(255, 255, 255, 0.9)";
      ctx.lineWidth = Math.max(1, rad / 3.5);
      ctx.stroke();
      if (labels) {
        ctx.fillStyle = "#1d2330";
        ctx.fillText(r.id, px, py - rad - 1);
      }
    }
    ctx.globalAlpha = 1;
    G.drawn = drawn;
  }

  /** The hover text of a cell: coordinates, costs, landmarks, robots there. */
  // one anytime point: "stage 2 anytime: total 40/3, bound 38/3, gap time=2, coral=0 at 1.2 s"
  function progressText(d) {
    const names = d.objectives || [];
    const gap = (d.gap || []).map((g, i) => `${names[i] ?? i}=${g}`).join(", ");
    const vec = (v) => (v || []).join("/");
    return `stage 2 ${d.stage2}${d.speculative ? " (speculative)" : ""}: total ${vec(d.total)},`
      + ` bound ${vec(d.lower_bound)}, gap ${gap} at ${Number(d.seconds).toFixed(1)} s`;
  }

  function describeCell(x, y) {
    const dom = M.dom;
    if (x < 0 || y < 0 || x >= dom.width || y >= dom.height) return "";
    const parts = [`[${x}, ${y}]`];
    if (dom.grid[y][x] === "@") parts.push("blocked");
    else {
      const costs = dom.objectives.filter((o) => o.layer).map((o) => `${o.name} ${o.layer[y][x]}`);
      if (costs.length) parts.push(costs.join(", "));
    }
    for (const lm of dom.landmarks) {
      const slot = lm.slots.findIndex(([sx, sy]) => sx === x && sy === y);
      if (lm.cell[0] === x && lm.cell[1] === y) parts.push(`landmark ${lm.name} (${lm.configuration} ${lm.team_size})`);
      if (slot >= 0) parts.push(`slot ${slot} of ${lm.name}`);
    }
    for (const r of M.robots.values()) {
      if (Math.round(r.x) === x && Math.round(r.y) === y) parts.push(`robot ${r.id}`);
      if (r.goal && r.goal[0] === x && r.goal[1] === y) parts.push(`goal of ${r.id}`);
    }
    return parts.join(" · ");
  }

  // -- side panel ------------------------------------------------------------------------------
  function buildLayerSelect() {
    ui.layer.textContent = "";
    ui.layer.append(new Option("none", "-1"));
    M.dom.objectives.forEach((o, i) => {
      const [lo, hi] = layerRange(M.dom, o);
      ui.layer.append(new Option(hi > lo ? o.name : `${o.name} (uniform)`, String(i)));
    });
    ui.layer.value = String(M.layer);
  }

  function buildBeliefBars() {
    ui.belief.textContent = "";
    M.bars = new Map();
    for (const c of M.dom.contexts) {
      const row = el("div", "bar");
      row.dataset.context = c.name;
      const name = el("span", "name", c.name);
      name.title = `order: ${c.order.join(" > ")}`;
      const track = el("span", "track");
      const fill = el("span", "fill");
      track.append(fill);
      const val = el("span", "val", "");
      row.append(name, track, val);
      ui.belief.append(row);
      M.bars.set(c.name, { row, fill, val });
    }
  }

  function renderUI() {
    const a = ui.app;
    if (!M) {
      a.dataset.mode = "idle";
      a.dataset.mission = "";
      ui.title.textContent = "No mission selected";
      return;
    }
    const info = M.info || {};
    a.dataset.mission = M.id;
    a.dataset.mode = M.mode;
    a.dataset.status = M.status;
    a.dataset.phase = M.phase;
    a.dataset.step = String(M.step);
    a.dataset.entropy = String(M.entropy);
    a.dataset.bits = M.bits.toFixed(3);
    a.dataset.inferred = M.inferred && !M.undetermined ? M.inferred : "";
    ui.title.textContent = `${M.id} · ${M.dom.name} · ${info.algorithm || ""} · ${M.robots.size} robots`;
    ui.status.textContent = M.status;
    ui.status.className = `st-${M.status}`;
    ui.phase.textContent = M.phase;
    ui.step.textContent = String(M.step);
    const alive = [...M.robots.values()].filter((r) => r.alive).length;
    ui.robots.textContent = `${alive} / ${M.robots.size} alive`;
    ui.detail.textContent = M.detail || "";
    for (const [name, bar] of M.bars) {
      const p = M.belief[name] || 0;
      bar.fill.style.width = `${(100 * p).toFixed(1)}%`;
      bar.val.textContent = p.toFixed(3);
      bar.row.classList.toggle("zero", p <= 1e-12);
      bar.row.classList.toggle("inferred", name === M.inferred);
    }
    ui.bits.textContent = `H = ${M.entropy} (count, the paper's) · ${M.bits.toFixed(3)} bits (Shannon)`;
    ui.readings.textContent = "";
    if (M.readings) {
      const R = M.readings;
      ui.readings.append(el("div", "head", `readings at ${R.landmark} (step ${R.step})`));
      for (const r of R.list) {
        const chip = el("span", r.disagrees ? "reading dissent" : "reading", `${r.robot}: ${r.reading}`);
        chip.dataset.robot = r.robot;
        if (r.disagrees) chip.title = "disagrees with the team's observation";
        ui.readings.append(chip);
      }
    }
    ui.inferred.textContent = "";
    if (M.inferred) {
      const head = el("div");
      head.append(
        M.undetermined ? "Most likely context " : "Inferred context ",
        el("span", "ctx", M.inferred),
        M.undetermined ? " (belief did not collapse)" : "",
      );
      ui.inferred.append(head);
      const order = M.order || (M.dom.contexts.find((c) => c.name === M.inferred) || {}).order;
      if (order) {
        const line = el("div", "order");
        line.id = "inferred-order";
        order.forEach((o, k) => {
          if (k) line.append(el("span", "sep", "›"));
          line.append(el("span", "chip", o));
        });
        ui.inferred.append(line);
      }
    } else {
      ui.inferred.append(el("span", "pending", `not yet known (H = ${M.entropy})`));
    }
  }

  function renderLog() {
    ui.log.replaceChildren(...M.log.slice(0, 40).map((line) => el("li", "", line)));
  }

  function renderChart() {
    const c = ui.entropy;
    const dpr = window.devicePixelRatio || 1;
    const w = c.clientWidth || 300;
    const h = c.clientHeight || 130;
    if (c.width !== Math.round(w * dpr) || c.height !== Math.round(h * dpr)) {
      c.width = Math.round(w * dpr);
      c.height = Math.round(h * dpr);
    }
    const ctx = c.getContext("2d");
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.clearRect(0, 0, w, h);
    const pad = { l: 28, r: 10, t: 8, b: 22 };
    const hist = M.history;
    const last = hist[hist.length - 1];
    const xmax = Math.max(10, M.step, last.step, M.replay ? M.replay.T : 0);
    const ymax = Math.max(1, M.h0);
    const X = (s) => pad.l + ((w - pad.l - pad.r) * s) / xmax;
    const Y = (e) => pad.t + ((h - pad.t - pad.b) * (ymax - e)) / ymax;
    ctx.strokeStyle = "#d9dde5";
    ctx.fillStyle = "#667085";
    ctx.lineWidth = 1;
    ctx.font = "11px system-ui, sans-serif";
    ctx.textAlign = "right";
    ctx.textBaseline = "middle";
    for (let e = 0; e <= ymax; e++) {
      ctx.beginPath();
      ctx.moveTo(pad.l, Y(e) + 0.5);
      ctx.lineTo(w - pad.r, Y(e) + 0.5);
      ctx.stroke();
      ctx.fillText(String(e), pad.l - 6, Y(e));
    }
    ctx.textAlign = "center";
    ctx.textBaseline = "top";
    const tick = Math.max(1, Math.ceil(xmax / 6 / 5) * 5);
    for (let s = 0; s <= xmax; s += tick) ctx.fillText(String(s), X(s), h - pad.b + 5);
    ctx.textAlign = "right";
    ctx.textBaseline = "bottom";
    ctx.fillText("step", w - pad.r, h - pad.b - 2);
    ctx.textAlign = "left";
    ctx.textBaseline = "top";
    ctx.fillText("H", 2, 0);
    ctx.textAlign = "right";
    ctx.fillStyle = "#2f6fed";
    ctx.fillText("count", w - pad.r - 52, 0);
    ctx.fillStyle = "#e07b00";
    ctx.fillText("- - bits", w - pad.r, 0);
    ctx.fillStyle = "#667085";
    // the entropy: a step function, from the prior to now
    const end = M.replay ? M.replay.at : M.step;
    ctx.strokeStyle = "#2f6fed";
    ctx.lineWidth = 2;
    ctx.beginPath();
    let prev = null;
    for (const p of hist) {
      if (M.replay && p.step > end) break;
      if (prev === null) ctx.moveTo(X(p.step), Y(p.entropy));
      else {
        ctx.lineTo(X(p.step), Y(prev.entropy));
        ctx.lineTo(X(p.step), Y(p.entropy));
      }
      prev = p;
    }
    ctx.lineTo(X(Math.max(prev.step, end)), Y(prev.entropy));
    ctx.stroke();
    ctx.fillStyle = "#2f6fed";
    for (const p of hist) {
      if (M.replay && p.step > end) break;
      ctx.beginPath();
      ctx.arc(X(p.step), Y(p.entropy), 3, 0, 2 * Math.PI);
      ctx.fill();
    }
    // Shannon entropy in bits beside it, dashed (log2 n <= n - 1: the same axis holds both)
    ctx.strokeStyle = "#e07b00";
    ctx.lineWidth = 1.5;
    ctx.setLineDash([4, 3]);
    ctx.beginPath();
    prev = null;
    for (const p of hist) {
      if (M.replay && p.step > end) break;
      const b = p.bits ?? p.entropy;
      if (prev === null) ctx.moveTo(X(p.step), Y(b));
      else {
        ctx.lineTo(X(p.step), Y(prev));
        ctx.lineTo(X(p.step), Y(b));
      }
      prev = b;
    }
    if (prev !== null) ctx.lineTo(X(Math.max(hist[hist.length - 1].step, end)), Y(prev));
    ctx.stroke();
    ctx.setLineDash([]);
    if (M.replay) {
      ctx.strokeStyle = "rgba(29, 35, 48, 0.5)";
      ctx.setLineDash([3, 3]);
      ctx.beginPath();
      ctx.moveTo(X(end) + 0.5, pad.t);
      ctx.lineTo(X(end) + 0.5, h - pad.b);
      ctx.stroke();
      ctx.setLineDash([]);
    }
  }

  // -- the frame loop --------------------------------------------------------------------------
  function frame(now) {
    requestAnimationFrame(frame);
    const perf = G.perf;
    if (perf.lastFrame) {
      perf.intervals.push(now - perf.lastFrame);
      if (perf.intervals.length > PERF_WINDOW) perf.intervals.shift();
    }
    perf.lastFrame = now;
    if (!M || !G.geo) return;
    const t0 = performance.now();
    drain(now);
    if (M.mode === "replay" && M.playing) {
      M.rt = Math.min(M.replay.T, M.rt + (REPLAY_STEPS_PER_SECOND * (now - (M.lastPlay || now))) / 1000);
      M.lastPlay = now;
      applyReplayAt(M.rt);
      if (M.rt >= M.replay.T) setPlaying(false);
    }
    const d = M.dirty;
    let drew = false;
    if (d.base) {
      renderBase();
      d.base = false;
      drew = true;
    }
    if (d.overlay) {
      renderOverlay();
      d.overlay = false;
      d.live = true;
    }
    if (d.ui) {
      renderUI();
      d.ui = false;
    }
    if (d.log) {
      renderLog();
      d.log = false;
    }
    if (d.chart) {
      renderChart();
      d.chart = false;
    }
    if (updatePositions(now) || d.live) {
      drawLive();
      d.live = false;
      drew = true;
    }
    if (drew) {
      perf.frames++;
      perf.work.push(performance.now() - t0);
      if (perf.work.length > PERF_WINDOW) perf.work.shift();
    }
  }

  function setPlaying(on) {
    if (!M || !M.replay) return;
    if (on && M.rt >= M.replay.T) M.rt = 0;
    M.playing = on;
    M.lastPlay = 0;
    ui.play.textContent = on ? "Pause" : "Play";
  }

  // -- mission list and start form ---------------------------------------------------------------
  async function refreshMissions() {
    let list;
    try {
      list = (await getJSON(api.missions())).missions;
    } catch (err) {
      setOptions([{ value: "", label: `missions unavailable: ${err.message}`, disabled: true }]);
      return;
    }
    list.sort((a, b) => b.created - a.created);
    setOptions(
      list.map((m) => ({ value: m.id, label: `${m.id} · ${m.domain} · ${m.robots.length} robots · ${m.status}` })),
    );
    if (M && M.id) {
      const known = list.find((m) => m.id === M.id);
      if (known && M.mode === "live" && !TERMINAL.has(M.status)) M.info = known;
    }
  }

  function setOptions(items) {
    const keep = ui.select.value || (M && M.id) || "";
    ui.select.textContent = "";
    ui.select.append(new Option(items.length ? "— pick a mission —" : "— no missions yet —", ""));
    for (const it of items) {
      const o = new Option(it.label, it.value);
      o.disabled = !!it.disabled;
      ui.select.append(o);
    }
    if (items.some((it) => it.value === keep)) ui.select.value = keep;
  }

  async function loadDomains() {
    const list = await getJSON(api.domains());
    ui.startDomain.textContent = "";
    for (const d of list) {
      G.summaries.set(d.name, d);
      ui.startDomain.append(new Option(`${d.name} (${d.width}x${d.height}, ${d.max_robots} robots)`, d.name));
    }
    ui.startDomain.value = list.some((d) => d.name === "salp-hardware") ? "salp-hardware" : list[0]?.name;
    onStartDomain();
  }

  function onStartDomain() {
    const d = G.summaries.get(ui.startDomain.value);
    if (!d) return;
    ui.startRobots.max = String(d.max_robots);
    ui.startRobots.value = String(Math.min(d.max_robots, Number(ui.startRobots.value) || 5));
    ui.startContext.textContent = "";
    ui.startContext.append(new Option("(not given)", ""));
    for (const c of d.contexts) ui.startContext.append(new Option(c.name, c.name));
  }

  async function startMission(ev) {
    ev.preventDefault();
    ui.startError.textContent = "";
    const body = {
      domain: ui.startDomain.value,
      robots: Number(ui.startRobots.value),
      stage1: ui.startAlgorithm.value,
    };
    if (ui.startContext.value) body.true_context = ui.startContext.value;
    if (ui.startId.value.trim()) body.id = ui.startId.value.trim();
    try {
      const info = await getJSON(api.missions(), {
        method: "POST",
        headers: { "Content-Type": "application/json", Accept: "application/json" },
        body: JSON.stringify(body),
      });
      ui.startDetails.open = false;
      await refreshMissions();
      await selectMission(info.id);
    } catch (err) {
      ui.startError.textContent = err.message;
    }
  }

  // -- debug and test hooks ----------------------------------------------------------------------
  /** A view of a domain with n robots at its starts and no mission: for the load test. */
  async function synthetic(domain, n) {
    const token = ++G.token;
    closeStream();
    const dom = await domainDetail(domain);
    if (token !== G.token) return;
    const view = newView(`synthetic-${domain}`, dom, "live");
    view.info = { algorithm: "synthetic" };
    view.status = "running";
    for (let i = 0; i < n; i++) addRobot(view, `r${i}`, i, dom.starts[i], dom.goals[i]);
    setView(view);
  }

  window.__dashboard = {
    state() {
      if (!M) return null;
      const robots = {};
      for (const r of M.robots.values()) robots[r.id] = { x: r.x, y: r.y, alive: r.alive };
      return {
        mission: M.id,
        mode: M.mode,
        status: M.status,
        phase: M.phase,
        step: M.step,
        entropy: M.entropy,
        bits: M.bits,
        readings: M.readings ? M.readings.list.map((r) => ({ ...r })) : null,
        belief: { ...M.belief },
        inferred: M.inferred,
        order: M.order,
        history: M.history.map((p) => ({ ...p })),
        plan: M.plan ? M.plan.plan_id : null,
        replayT: M.replay ? M.replay.T : null,
        robots,
        events: G.perf.events,
      };
    },
    drawn: () => ({ ...G.drawn }),
    perf() {
      const p = G.perf;
      return {
        frames: p.frames,
        events: p.events,
        work_p50: percentile(p.work, 0.5),
        work_p95: percentile(p.work, 0.95),
        work_max: p.work.length ? Math.max(...p.work) : 0,
        interval_p50: percentile(p.intervals, 0.5),
        interval_p95: percentile(p.intervals, 0.95),
        samples: p.work.length,
      };
    },
    resetPerf() {
      G.perf.work = [];
      G.perf.intervals = [];
      G.perf.frames = 0;
      G.perf.events = 0;
    },
    enqueue,
    select: selectMission,
    synthetic,
    replayAt(t) {
      if (!M || !M.replay) return false;
      setPlaying(false);
      M.rt = t;
      applyReplayAt(t);
      return true;
    },
  };

  // -- wiring ------------------------------------------------------------------------------------
  ui.select.addEventListener("change", () => {
    selectMission(ui.select.value).catch((err) => {
      ui.title.textContent = `cannot open ${ui.select.value}: ${err.message}`;
    });
  });
  ui.refresh.addEventListener("click", () => refreshMissions());
  ui.startDomain.addEventListener("change", onStartDomain);
  ui.startForm.addEventListener("submit", startMission);
  ui.layer.addEventListener("change", () => {
    if (!M) return;
    M.layer = Number(ui.layer.value);
    M.dirty.base = true;
  });
  ui.slider.addEventListener("input", () => {
    if (!M || !M.replay) return;
    setPlaying(false);
    M.rt = Number(ui.slider.value);
    applyReplayAt(M.rt);
  });
  ui.play.addEventListener("click", () => setPlaying(!(M && M.playing)));
  ui.base.addEventListener("mousemove", (e) => {
    if (!M || !G.geo) return;
    const x = Math.floor(e.offsetX / G.geo.cs);
    const y = Math.floor(e.offsetY / G.geo.cs);
    const key = `${x},${y}`;
    if (key !== ui.base.dataset.cell) {
      ui.base.dataset.cell = key;
      ui.base.title = describeCell(x, y);
    }
  });
  new ResizeObserver(() => layout()).observe(ui.wrap);
  window.addEventListener("resize", () => M && (M.dirty.chart = true));

  // -- login: the token is sent once, in a POST body, for an HttpOnly SameSite=Strict
  // session cookie; fetch() and EventSource then carry the cookie, no URL holds the token
  function showLogin(on) {
    ui.loginForm.hidden = !on;
    ui.logout.hidden = on;
    if (on) ui.loginToken.focus();
  }

  async function loggedIn() {
    const resp = await fetch("/auth/whoami", { headers: { Accept: "application/json" } });
    if (!resp.ok) return false;
    const who = await resp.json();
    return Boolean(who && who.role);
  }

  ui.loginForm.addEventListener("submit", async (e) => {
    e.preventDefault();
    ui.loginError.textContent = "";
    const token = ui.loginToken.value.trim();
    ui.loginToken.value = "";
    try {
      await getJSON("/auth/login", {
        method: "POST",
        headers: { "Content-Type": "application/json", Accept: "application/json" },
        body: JSON.stringify({ token }),
      });
    } catch (err) {
      ui.loginError.textContent = `login failed: ${err.message}`;
      showLogin(true);
      return;
    }
    showLogin(false);
    boot();
  });
  ui.logout.addEventListener("click", async () => {
    await fetch("/auth/logout", { method: "POST" });
    if (G.es) G.es.close();
    showLogin(true);
  });

  let booted = false;
  function boot() {
    loadDomains().catch((err) => {
      ui.startError.textContent = `domains unavailable: ${err.message}`;
    });
    refreshMissions().then(() => {
      const m = /mission=([^&]+)/.exec(location.hash);
      if (m) selectMission(decodeURIComponent(m[1])).catch(() => {});
    });
    if (booted) return;
    booted = true;
    setInterval(() => {
      if (!document.hidden && ui.loginForm.hidden) refreshMissions();
    }, LIST_REFRESH_MS);
  }

  showEmpty(true);
  requestAnimationFrame(frame);
  loggedIn().then((ok) => {
    showLogin(!ok);
    if (ok) boot();
  });
})();
