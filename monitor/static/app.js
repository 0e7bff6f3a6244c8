// chaincatch monitor page: draws the frames it is fed, live (server-sent events) or replayed
// (a whole trace fetched once). It computes no game logic: leader, target, presence and
// timings are shown when the frames carry them. Frames arrive faster than they can be
// drawn? Only the latest is drawn, once per animation frame; the timeline keeps every event.
// What a frame or a trace says is data, never markup: every text goes in as text
// (textContent, `el`), and every frame is checked field by field (`checks`) before any view
// sees it, so that a hostile trace or publisher can neither run script here nor break a view.
"use strict";

(() => {
  const K_CIRCLE_STRATEGIES = ["k-circle", "k-circle-rotation", "sliding-slope"];
  const TIMELINE_MAX = 300;
  const $ = (selector) => document.querySelector(selector);
  // a robot's entry in a map of a frame (its own key only: a robot named "constructor" too)
  const own = (map, key) => (map && Object.hasOwn(map, key) ? map[key] : undefined);

  // ---- what the page shows: one game, its current frame, its timeline so far ----------
  const view = {
    mode: null, game: null, games: [], header: null, frame: null, result: null,
    timeline: [], missed: {}, received: 0, drawn: 0, skipped: 0, dropped: 0, error: "", rejected: 0, poses: null,
    labels: [], endedAt: 0,  // the names drawn on the arena; when the result came
    selected: null, layout: null,  // the agent clicked (its --explain shown), the arena's layout
  };
  const replay = { frames: [], events: [], playing: false, speed: 25, index: 0, last: 0, carry: 0 };
  let drawPending = false;
  let eventSource = null;

  function colours() {
    const css = getComputedStyle(document.documentElement);
    const get = (name) => css.getPropertyValue(name).trim();
    return {
      wall: get("--wall"), floor: get("--floor"), line: get("--line"),
      catcher: get("--catcher"), escapee: get("--escapee"), chain: get("--chain"),
      leader: get("--leader"), target: get("--target"),
      broken: get("--broken"), stretched: get("--stretched"), end: get("--end"), ink: get("--ink"),
      seen: get("--seen"), stray: get("--stray"),
    };
  }
  const COLOURS = colours();


  // ---- checks: every frame, field by field, before any view sees it ----------------------
  const ROLES = ["catcher", "escapee", "chain"];
  const PRESENCE = ["alive", "missing"];
  const checks = (() => {
    const isInt = (v) => Number.isInteger(v);
    const isNum = (v) => typeof v === "number" && Number.isFinite(v);
    const isObj = (v) => v !== null && typeof v === "object" && !Array.isArray(v);
    const isScalar = (v) => v === null || ["string", "number", "boolean"].includes(typeof v);
    const fail = (what) => { throw new Error(what); };
    const need = (ok, what) => { if (!ok) fail(what); };
    const optional = (v, test) => v === undefined || test(v);
    const isId = (n) => (v) => isInt(v) && v >= 0 && v < n;
    const ids = (list, n, where) => {
      need(Array.isArray(list) && list.every(isId(n)), `${where} must be a list of agent ids`);
    };
    const events = (list, n, where, withReason) => {
      need(Array.isArray(list), `${where} must be a list`);
      for (const e of list) {
        need(isObj(e) && isInt(e.step) && e.step >= 0, `${where}: an event has a cycle`);
        need(isId(n)(e.by) && isId(n)(e.caught), `${where}: an event names two agents`);
        need(withReason ? typeof e.reason === "string" : optional(e.reason, (r) => typeof r === "string"),
          `${where}: a reason is text`);
      }
    };
    const cellIn = (h) => (c) => Array.isArray(c) && c.length === 2 && isInt(c[0]) && isInt(c[1])
      && c[0] >= 0 && c[0] < h.width && c[1] >= 0 && c[1] < h.height;
    const pair = (c) => Array.isArray(c) && c.length === 2 && isInt(c[0]) && isInt(c[1]);
    const costs = (list, count) => Array.isArray(list) && list.length === count
      && list.every((c) => c === null || isNum(c));

    function header(h) {
      need(isObj(h), "a header is an object");
      for (const k of ["width", "height", "max_steps"]) need(isInt(h[k]) && h[k] >= 1, `header ${k} is a count`);
      for (const k of ["diameter", "r1", "r2"]) need(isNum(h[k]), `header ${k} is a number`);
      need(isInt(h.seed), "header seed is an integer");
      need(isObj(h.params), "header params is an object");
      for (const k of ["escapee", "chain", "catch_by"]) {
        need(optional(h.params[k], (v) => typeof v === "string"), `params ${k} is text`);
      }
      for (const k of ["k", "slope_leg", "link_slack"]) need(optional(h.params[k], isNum), `params ${k} is a number`);
      need(optional(h.rate, isNum) && optional(h.started, isNum), "header rate and start are numbers");
      need(optional(h.hardware, (v) => typeof v === "boolean"), "header hardware is true or false");
      need(optional(h.game, (v) => typeof v === "string"), "header game is text");
      need(Array.isArray(h.agents) && h.agents.length > 0, "header agents is a list");
      h.agents.forEach((a, i) => {
        need(isObj(a) && a.id === i, `agent ${i} has id ${i}`);
        need(typeof a.name === "string" && a.name.length > 0, `agent ${i} has a name`);
        need(cellIn(h)([a.x, a.y]) && ROLES.includes(a.role), `agent ${i} has a cell and a role`);
      });
    }

    function step(f, h) {
      const n = h.agents.length;
      need(isObj(f) && isInt(f.step) && f.step >= 0, "a step frame has its cycle");
      const where = `step ${f.step}`;
      need(Array.isArray(f.positions) && f.positions.length === n && f.positions.every(cellIn(h)),
        `${where}: one cell in the arena per agent`);
      need(Array.isArray(f.roles) && f.roles.length === n && f.roles.every((r) => ROLES.includes(r)),
        `${where}: one role per agent`);
      ids(f.chain, n, `${where} chain`);
      ids(f.missed, n, `${where} missed`);
      events(f.catches, n, `${where} catches`, false);
      events(f.rejected, n, `${where} rejected`, true);
      for (const k of ["leader", "target"]) {
        need(f[k] === undefined || f[k] === null || f[k] === -1 || isId(n)(f[k]), `${where} ${k} is an agent`);
      }
      for (const k of ["skipped", "trap", "dropped"]) {
        need(f[k] === undefined || f[k] === null || (isInt(f[k]) && f[k] >= 0), `${where} ${k} is a count`);
      }
      const map = (k, test) => need(optional(f[k], (m) => isObj(m) && Object.values(m).every(test)),
        `${where} ${k} maps robots to values`);
      map("presence", (v) => PRESENCE.includes(v));
      map("decision_ms", isNum);
      map("link_health", (v) => isScalar(v) || (isObj(v) && Object.values(v).every(isScalar)));
      if (f.explain !== undefined && f.explain !== null) {
        need(Array.isArray(f.explain) && f.explain.length === n, `${where} explain: one entry per agent`);
        f.explain.forEach((e) => { if (e !== null) decision(e, where); });
      }
    }

    function decision(e, where) {
      need(isObj(e) && typeof e.strategy === "string" && typeof e.why === "string", `${where}: a decision says why`);
      need(Array.isArray(e.cells) && e.cells.every(pair) && pair(e.chosen), `${where}: a decision has cells`);
      const count = e.cells.length;
      need(Array.isArray(e.blocked) && e.blocked.length === count && e.blocked.every((b) => typeof b === "boolean"),
        `${where}: one blocked flag per cell`);
      need(costs(e.cost, count), `${where}: one cost per cell`);
      for (const k of ["terms", "measures"]) {
        need(optional(e[k], (t) => isObj(t) && Object.values(t).every((c) => costs(c, count))),
          `${where}: ${k} give one cost per cell`);
      }
    }

    function result(r, h) {
      const n = h.agents.length;
      need(isObj(r) && typeof r.finished === "boolean", "result finished is true or false");
      for (const k of ["steps", "missed_moves"]) {
        need(optional(r[k], (v) => isInt(v) && v >= 0), `result ${k} is a count`);
      }
      need(isInt(r.steps), "result steps is a count");
      events(r.catches === undefined ? [] : r.catches, n, "result catches", false);
      events(r.rejected_catches === undefined ? [] : r.rejected_catches, n, "result rejected_catches", true);
      ids(r.chain_order === undefined ? [] : r.chain_order, n, "result chain_order");
    }

    function games(m) {
      need(isObj(m) && Array.isArray(m.games), "a game list is a list");
      for (const g of m.games) {
        need(isObj(g) && typeof g.game === "string" && isInt(g.agents), "a game has an id and agents");
        for (const k of ["escapee", "chain"]) need(g[k] === null || typeof g[k] === "string", `a game's ${k} is text`);
        need(typeof g.over === "boolean", "a game is over or not");
      }
    }

    function camera(f) {
      need(isObj(f) && isInt(f.frame) && f.frame >= 0 && isNum(f.time), "a camera frame has its number and time");
      if (f.type === "image") {
        need(typeof f.jpeg === "string" && /^\/9j\/[A-Za-z0-9+/]*={0,2}$/.test(f.jpeg), "an image is a JPEG in base64");
        return;
      }
      need(isObj(f.robots), "poses map robots to poses");
      for (const pose of Object.values(f.robots)) {
        need(isObj(pose) && typeof pose.seen === "boolean", "a pose says whether it was seen");
        need(["x", "y", "heading", "confidence"].every((k) => isNum(pose[k])), "a pose is numbers");
      }
    }

    return { header, step, result, games, camera };
  })();

  // ---- the frame model --------------------------------------------------------------------
  function startFrame(header) {
    return {
      type: "step", step: 0, positions: header.agents.map((a) => [a.x, a.y]),
      roles: header.agents.map((a) => a.role), chain: [], catches: [], rejected: [], missed: [],
    };
  }

  function startGame(header) {
    view.header = header;
    view.game = header.game || view.game;
    view.frame = startFrame(header);
    view.result = null;
    view.poses = null;
    $("#camera-card").hidden = true;
    view.timeline = [];
    view.missed = {};
    view.skipped = 0;
    view.dropped = 0;
    view.received = 0;
    selectGame(view.game);
    buildRobotRows(header);
    $("#robots").className = "";
    resetTimeline();
    if (view.mode === "live") setStatus("connected", "ok");
    $("#result").hidden = true;
    showStrategies(header);
    requestDraw();
  }

  function eventsOf(frame) {
    const catches = (frame.catches || []).map((e) => ({ ...e, kind: "catch" }));
    const rejected = (frame.rejected || []).map((e) => ({ ...e, kind: "rejected" }));
    return catches.concat(rejected).sort((a, b) => (a.step || 0) - (b.step || 0));
  }

  function takeStep(frame) {
    if (!view.header) return;
    view.timeline = view.timeline.concat(eventsOf(frame));
    for (const id of frame.missed || []) view.missed[id] = (view.missed[id] || 0) + 1;
    view.skipped += frame.skipped || 0;
    view.dropped += frame.dropped || 0;
    view.received += 1;
    view.frame = frame;
    view.result = null;  // a step after a result: the game went on (the server dropped it)
    requestDraw();
  }

  // ---- the overhead camera: where each robot was seen, and its latest frame -------------
  function takePoses(poses) {
    if (!view.header) return;
    view.poses = poses;
    $("#robots").classList.add("has-seen");
    requestDraw();
  }

  function showImage(image) {
    const card = $("#camera-card");
    card.hidden = false;
    $("#camera").src = `data:image/jpeg;base64,${image.jpeg}`;  // checked: base64 of a JPEG
    setText($("#camera-caption"), `frame ${image.frame} · ${image.time.toFixed(1)} s`);
  }

  function poseOf(id) {
    return view.poses ? own(view.poses.robots, view.header.agents[id].name) : undefined;
  }

  // Where the camera saw each robot: a dark ring with its heading, joined to the robot's
  // game cell by a dashed line when it stands a cell or more away from it (a stray).
  function drawObserved(ctx, g, frame) {
    if (!view.poses) return;
    frame.positions.forEach(([x, y], id) => {
      const pose = poseOf(id);
      if (!pose || !pose.seen) return;
      const px = g.ex(pose.x);
      const py = g.ey(pose.y);
      if (Math.floor(pose.x) !== x || Math.floor(pose.y) !== y) {
        ctx.strokeStyle = COLOURS.stray;
        ctx.lineWidth = 1.5 * g.ratio;
        ctx.setLineDash([3 * g.ratio, 3 * g.ratio]);
        ctx.beginPath();
        ctx.moveTo(g.cx(x), g.cy(y));
        ctx.lineTo(px, py);
        ctx.stroke();
        ctx.setLineDash([]);
      }
      const r = Math.max(g.cell * 0.3, 3 * g.ratio);
      const a = (pose.heading * Math.PI) / 180;  // counter-clockwise from +x; y is up
      ctx.strokeStyle = COLOURS.seen;
      ctx.lineWidth = 1.5 * g.ratio;
      ctx.beginPath();
      ctx.arc(px, py, r, 0, 2 * Math.PI);
      ctx.moveTo(px, py);
      ctx.lineTo(px + 1.8 * r * Math.cos(a), py - 1.8 * r * Math.sin(a));
      ctx.stroke();
    });
  }

  function seenText(id, frame) {
    const pose = poseOf(id);
    if (!pose) return ["", ""];
    if (!pose.seen) return ["not seen", "unseen"];
    const [x, y] = frame.positions[id];
    const off = Math.floor(pose.x) !== x || Math.floor(pose.y) !== y;
    return [`${pose.x.toFixed(1)}, ${pose.y.toFixed(1)}`, off ? "stray" : ""];
  }

  function takeResult(result) {
    view.result = result;
    view.endedAt = Date.now() / 1000;
    requestDraw();
  }

  // ---- live: server-sent events -----------------------------------------------------------
  function connectLive(game) {
    if (eventSource) eventSource.close();
    view.header = null;
    const query = game ? `?game=${encodeURIComponent(game)}` : "";
    eventSource = new EventSource(`/events${query}`);
    const on = (kind, check, handler) => eventSource.addEventListener(kind, (e) => {
      let frame;
      try {
        frame = JSON.parse(e.data);
        check(frame);
      } catch (error) {
        return reject(kind, error);
      }
      handler(frame);
    });
    on("header", checks.header, startGame);
    on("step", (f) => checks.step(f, needHeader()), takeStep);
    on("result", (f) => checks.result(f, needHeader()), takeResult);
    on("games", checks.games, (message) => showGames(message.games));
    on("poses", checks.camera, takePoses);
    on("image", checks.camera, showImage);
    eventSource.onopen = () => setStatus("connected", "ok");
    eventSource.onerror = () => setStatus("reconnecting…", "bad");
  }

  function needHeader() {
    if (!view.header) throw new Error("a frame before its game's header");
    return view.header;
  }

  // A frame that fails its checks is dropped, counted and named; the view goes on.
  function reject(kind, error) {
    view.rejected += 1;
    view.error = `a ${kind} frame was dropped: ${error.message}`;
    setText($("#rejected"), `${view.rejected} bad ${view.rejected === 1 ? "frame" : "frames"} dropped (the last: ${view.error})`);
    $("#rejected").hidden = false;
  }

  function selectGame(game) {
    const select = $("#game");
    if (Array.from(select.options).some((option) => option.value === game)) select.value = game;
  }

  function showGames(games) {
    view.games = games;
    const select = $("#game");
    const chosen = view.game;
    select.textContent = "";
    for (const g of games) {
      const option = document.createElement("option");
      option.value = g.game;
      option.textContent = `${g.game} · ${g.agents} agents · ${g.escapee}/${g.chain}${g.over ? " · over" : ""}`;
      option.selected = g.game === chosen;
      select.append(option);
    }
    if (!games.length && !view.header) setStatus("waiting for a game", "");
  }

  // ---- replay: the whole trace, played here -----------------------------------------------
  function decodeReplay(compact) {
    const counts = [compact.steps, compact.moves, compact.roles, compact.chain, compact.rest];
    if (!counts.every(Array.isArray) || !counts.every((list) => list.length === compact.steps.length)
      || !Array.isArray(compact.role_table) || !Array.isArray(compact.chain_table)) {
      throw new Error("this trace cannot be shown: its compact form is broken");
    }
    const header = { ...compact.header, game: compact.game };
    const roleTable = compact.role_table.map((codes) =>
      Array.from(codes, (c) => ["catcher", "escapee", "chain"][Number(c)]));
    const frames = [startFrame(header)];
    let positions = frames[0].positions;
    compact.steps.forEach((step, i) => {
      positions = applyMoves(positions, compact.moves[i]);
      frames.push({
        type: "step", step, positions, roles: roleTable[compact.roles[i]],
        chain: compact.chain_table[compact.chain[i]], catches: [], rejected: [], missed: [],
        ...compact.rest[i],
      });
    });
    return { header, frames, result: compact.result };
  }

  function checkedReplay(game) {
    // a trace is checked as a feed is: a bad line stops the replay with its reason
    try {
      checks.header(game.header);
      game.frames.forEach((frame) => checks.step(frame, game.header));
      if (game.result !== null && game.result !== undefined) checks.result(game.result, game.header);
    } catch (error) {
      throw new Error(`this trace cannot be shown: ${error.message}`);
    }
    return game;
  }

  function applyMoves(positions, move) {
    if (typeof move !== "string") return move;
    return positions.map(([x, y], j) => {
      const code = move.charCodeAt(j) - 48;
      return [x + Math.floor(code / 3) - 1, y + (code % 3) - 1];
    });
  }

  async function loadReplay() {
    const response = await fetch("/api/replay");
    if (!response.ok) throw new Error(`the trace did not load (HTTP ${response.status})`);
    const game = checkedReplay(decodeReplay(await response.json()));
    replay.frames = game.frames;
    replay.events = game.frames.flatMap(eventsOf);
    replay.result = game.result;
    startGame(game.header);
    showGames([{ game: game.header.game, agents: game.header.agents.length,
      escapee: game.header.params.escapee, chain: game.header.params.chain, over: true }]);
    const slider = $("#slider");
    slider.max = String(game.frames[game.frames.length - 1].step);
    $("#replay-controls").hidden = false;
    document.body.classList.add("replay");
    seekCycle(0);
    setStatus("paused", "");
  }

  function indexOfCycle(cycle) {
    const frames = replay.frames;
    let lo = 0;
    let hi = frames.length - 1;
    while (lo < hi) {  // the last frame whose step is <= cycle
      const mid = (lo + hi + 1) >> 1;
      if (frames[mid].step <= cycle) lo = mid; else hi = mid - 1;
    }
    return lo;
  }

  function seekIndex(index) {
    replay.index = Math.max(0, Math.min(index, replay.frames.length - 1));
    const frame = replay.frames[replay.index];
    const events = replay.events;
    let count = 0;
    while (count < events.length && events[count].step <= frame.step) count += 1;
    view.timeline = events.slice(0, count);
    view.missed = {};
    for (let i = 1; i <= replay.index; i += 1) {
      for (const id of replay.frames[i].missed) view.missed[id] = (view.missed[id] || 0) + 1;
    }
    view.frame = frame;
    view.result = replay.index === replay.frames.length - 1 ? replay.result : null;
    $("#slider").value = String(frame.step);
    requestDraw();
  }

  function seekCycle(cycle) {
    seekIndex(indexOfCycle(Number(cycle)));
  }

  function play() {
    if (replay.index >= replay.frames.length - 1) seekIndex(0);
    replay.playing = true;
    setStatus("playing", "ok");
    replay.last = performance.now();
    replay.carry = 0;
    requestAnimationFrame(tick);
  }

  function pause() {
    replay.playing = false;
    setStatus(replay.index >= replay.frames.length - 1 ? "at the end" : "paused", "");
  }

  function tick(now) {
    if (!replay.playing) return;
    replay.carry += ((now - replay.last) / 1000) * replay.speed;
    replay.last = now;
    const advance = Math.floor(replay.carry);
    if (advance > 0) {
      replay.carry -= advance;
      seekIndex(replay.index + advance);
      if (replay.index >= replay.frames.length - 1) pause();
    }
    if (replay.playing) requestAnimationFrame(tick);
  }

  function wireReplayControls() {
    $("#play").addEventListener("click", play);
    $("#pause").addEventListener("click", pause);
    $("#speed").addEventListener("change", (e) => { replay.speed = Number(e.target.value); });
    replay.speed = Number($("#speed").value);
    $("#slider").addEventListener("input", (e) => { pause(); seekCycle(e.target.value); });
    $("#timeline").addEventListener("click", (e) => {
      const item = e.target.closest("li[data-step]");
      if (view.mode === "replay" && item) { pause(); seekCycle(item.dataset.step); }
    });
  }

  // ---- drawing: once per animation frame, the latest frame only ---------------------------
  function requestDraw() {
    if (drawPending) return;
    drawPending = true;
    requestAnimationFrame(() => {
      drawPending = false;
      if (!view.header) return;
      view.drawn += 1;
      drawArena();
      updatePanel();
    });
  }

  function layout(canvas, header) {
    const box = $("#arena-box");
    const ratio = window.devicePixelRatio || 1;
    const width = Math.max(box.clientWidth, 200);
    const height = Math.max(Math.min(box.clientHeight, width), 200);
    canvas.width = Math.round(width * ratio);
    canvas.height = Math.round(height * ratio);
    const cell = Math.min(canvas.width / header.width, canvas.height / header.height);
    const ox = (canvas.width - cell * header.width) / 2;
    const oy = (canvas.height - cell * header.height) / 2;
    return {
      cell, ratio,
      // cell centres (agents) and cell edges (walls, slopes); y grows upwards
      cellAt: (px, py) => [Math.floor((px - ox) / cell), header.height - 1 - Math.floor((py - oy) / cell)],
      cx: (x) => ox + (x + 0.5) * cell,
      cy: (y) => oy + (header.height - 0.5 - y) * cell,
      ex: (x) => ox + x * cell,
      ey: (y) => oy + (header.height - y) * cell,
    };
  }

  function drawArena() {
    const canvas = $("#arena");
    const ctx = canvas.getContext("2d");
    const header = view.header;
    const frame = view.frame;
    const g = layout(canvas, header);
    view.layout = g;
    ctx.clearRect(0, 0, canvas.width, canvas.height);
    drawFloor(ctx, g, header);
    ctx.save();
    ctx.beginPath();
    ctx.rect(g.ex(1), g.ey(header.height - 1), (header.width - 2) * g.cell, (header.height - 2) * g.cell);
    ctx.clip();  // nothing is drawn over the walls (a K circle can reach past them)
    if (header.params.escapee === "sliding-slope") drawSlopes(ctx, g, header);
    if (K_CIRCLE_STRATEGIES.includes(header.params.escapee)) drawKCircle(ctx, g, header, frame);
    drawExplainCells(ctx, g, frame);
    drawChain(ctx, g, header, frame);
    drawAgents(ctx, g, header, frame);
    drawChainOrder(ctx, g, frame);
    drawLeaderTarget(ctx, g, frame);
    drawObserved(ctx, g, frame);
    drawLabels(ctx, g, header, frame);
    ctx.restore();
  }

  function drawFloor(ctx, g, header) {
    ctx.fillStyle = COLOURS.wall;  // rules.md, D1: the outer ring of cells is wall
    ctx.fillRect(g.ex(0), g.ey(header.height), header.width * g.cell, header.height * g.cell);
    ctx.fillStyle = COLOURS.floor;
    ctx.fillRect(g.ex(1), g.ey(header.height - 1), (header.width - 2) * g.cell, (header.height - 2) * g.cell);
    if (g.cell < 6 * g.ratio) return;
    ctx.strokeStyle = COLOURS.line;
    ctx.lineWidth = 1;
    ctx.beginPath();
    for (let x = 2; x < header.width - 1; x += 1) {
      ctx.moveTo(g.ex(x), g.ey(1)); ctx.lineTo(g.ex(x), g.ey(header.height - 1));
    }
    for (let y = 2; y < header.height - 1; y += 1) {
      ctx.moveTo(g.ex(1), g.ey(y)); ctx.lineTo(g.ex(header.width - 1), g.ey(y));
    }
    ctx.stroke();
  }

  function drawSlopes(ctx, g, header) {
    // rules.md, D9: a triangle in each corner, legs of slope_leg cells from the inner corner cell
    const leg = header.params.slope_leg;
    const w = header.width;
    const h = header.height;
    const corners = [[1, 1, 1, 1], [w - 1, 1, -1, 1], [1, h - 1, 1, -1], [w - 1, h - 1, -1, -1]];
    ctx.fillStyle = "rgba(47, 125, 224, 0.10)";
    ctx.strokeStyle = "rgba(47, 125, 224, 0.55)";
    ctx.lineWidth = 1.5 * g.ratio;
    for (const [x, y, sx, sy] of corners) {
      ctx.beginPath();
      ctx.moveTo(g.ex(x), g.ey(y));
      ctx.lineTo(g.ex(x + sx * leg), g.ey(y));
      ctx.lineTo(g.ex(x), g.ey(y + sy * leg));
      ctx.closePath();
      ctx.fill();
      ctx.stroke();
    }
  }

  function kCircleCentre(frame) {
    if (!frame.chain.length) return frame.roles.indexOf("catcher");
    return frame.leader !== undefined && frame.leader >= 0 ? frame.leader : -1;
  }

  function drawKCircle(ctx, g, header, frame) {
    const centre = kCircleCentre(frame);
    if (centre < 0) return;
    const [x, y] = frame.positions[centre];
    ctx.setLineDash([6 * g.ratio, 5 * g.ratio]);
    ctx.strokeStyle = "rgba(47, 125, 224, 0.6)";
    ctx.lineWidth = 1.5 * g.ratio;
    ctx.beginPath();
    ctx.arc(g.cx(x), g.cy(y), header.params.k * g.cell, 0, 2 * Math.PI);
    ctx.stroke();
    ctx.setLineDash([]);
  }

  function linkStyle(length, header) {
    const slack = header.params.link_slack || 0;
    // dashes in units of the line's width
    if (length >= header.r1 && length <= header.r2) return { colour: COLOURS.chain, dash: [] };
    if (length >= header.r1 - slack && length <= header.r2 + slack) {
      return { colour: COLOURS.stretched, dash: [2.5, 1.5] };  // rules.md, D5: valid only through the slack
    }
    return { colour: COLOURS.broken, dash: [1.6, 1.6] };
  }

  function drawChain(ctx, g, header, frame) {
    const chain = frame.chain;
    const width = Math.max(2, g.cell * 0.28);
    ctx.lineWidth = width;
    for (let i = 0; i + 1 < chain.length; i += 1) {
      const [x0, y0] = frame.positions[chain[i]];
      const [x1, y1] = frame.positions[chain[i + 1]];
      const style = linkStyle(Math.hypot(x1 - x0, y1 - y0), header);
      ctx.strokeStyle = style.colour;
      ctx.lineCap = style.dash.length ? "butt" : "round";  // round caps would fill the gaps
      ctx.setLineDash(style.dash.map((d) => d * width));
      ctx.beginPath();
      ctx.moveTo(g.cx(x0), g.cy(y0));
      ctx.lineTo(g.cx(x1), g.cy(y1));
      ctx.stroke();
    }
    ctx.setLineDash([]);
  }

  function drawLeaderTarget(ctx, g, frame) {
    const has = (id) => id !== undefined && id !== null && id >= 0;
    if (has(frame.leader) && has(frame.target)) {
      const [lx, ly] = frame.positions[frame.leader];
      const [tx, ty] = frame.positions[frame.target];
      ctx.strokeStyle = COLOURS.target;
      ctx.lineWidth = 1.2 * g.ratio;
      ctx.setLineDash([2 * g.ratio, 3 * g.ratio]);
      ctx.beginPath();
      ctx.moveTo(g.cx(lx), g.cy(ly));
      ctx.lineTo(g.cx(tx), g.cy(ty));
      ctx.stroke();
      ring(ctx, g, frame.positions[frame.target], COLOURS.target);
      ctx.setLineDash([]);
    }
    if (has(frame.leader)) ring(ctx, g, frame.positions[frame.leader], COLOURS.leader);
  }

  function ring(ctx, g, [x, y], colour) {
    ctx.strokeStyle = colour;
    ctx.lineWidth = Math.max(2, g.cell * 0.22);
    ctx.beginPath();
    ctx.arc(g.cx(x), g.cy(y), Math.max(g.cell * 0.95, 6 * g.ratio), 0, 2 * Math.PI);
    ctx.stroke();
  }

  function drawAgents(ctx, g, header, frame) {
    const radius = Math.max(g.cell * 0.45, 2.5 * g.ratio);
    const presence = frame.presence || {};
    const body = (header.diameter / 2) * g.cell;  // the robot's size: a catch is at <= D
    frame.positions.forEach(([x, y], id) => {
      const missing = own(presence, header.agents[id].name) === "missing";
      if (body > radius) {
        ctx.globalAlpha = 0.16;
        ctx.fillStyle = COLOURS[frame.roles[id]];
        ctx.beginPath();
        ctx.arc(g.cx(x), g.cy(y), body, 0, 2 * Math.PI);
        ctx.fill();
        ctx.globalAlpha = 1;
      }
      ctx.beginPath();
      ctx.arc(g.cx(x), g.cy(y), radius, 0, 2 * Math.PI);
      ctx.fillStyle = missing ? "#ffffff" : COLOURS[frame.roles[id]];
      ctx.strokeStyle = missing ? COLOURS[frame.roles[id]] : "rgba(0,0,0,0.35)";
      ctx.lineWidth = missing ? 2 * g.ratio : 0.8 * g.ratio;
      ctx.fill();
      ctx.stroke();
    });
  }

  // The chain in its order: each member's place (1 at chain[0]) beside it, both ends boxed.
  function drawChainOrder(ctx, g, frame) {
    const chain = frame.chain;
    if (!chain.length) return;
    const half = Math.max(g.cell * 0.75, 6 * g.ratio);
    ctx.strokeStyle = COLOURS.end;
    ctx.lineWidth = Math.max(1.5 * g.ratio, g.cell * 0.12);
    for (const id of new Set([chain[0], chain[chain.length - 1]])) {
      const [x, y] = frame.positions[id];
      ctx.strokeRect(g.cx(x) - half, g.cy(y) - half, 2 * half, 2 * half);
    }
    if (g.cell < 9 * g.ratio) return;  // too small for numbers: the ends still show
    ctx.font = `600 ${Math.round(9 * g.ratio)}px system-ui, sans-serif`;
    ctx.textAlign = "center";
    ctx.textBaseline = "middle";
    chain.forEach((id, place) => {
      const [x, y] = frame.positions[id];
      ctx.fillStyle = "#ffffff";
      ctx.fillText(String(place + 1), g.cx(x), g.cy(y));
    });
  }

  // Names beside the dots where they fit (else the id, else nothing): no two overlap.
  function drawLabels(ctx, g, header, frame) {
    const size = Math.round(11 * g.ratio);
    ctx.font = `${size}px system-ui, sans-serif`;
    ctx.textAlign = "left";
    ctx.textBaseline = "middle";
    ctx.lineJoin = "round";
    const placed = [];
    view.labels = [];
    const radius = Math.max(g.cell * 0.45, 2.5 * g.ratio);
    const dots = frame.positions.map(([x, y]) => [g.cx(x), g.cy(y)]);
    frame.positions.forEach((_, id) => {
      const [px, py] = dots[id];
      for (const text of [header.agents[id].name, String(id)]) {
        const box = { x: px + radius + 2 * g.ratio, y: py - size * 0.6, w: ctx.measureText(text).width, h: size * 1.2 };
        const free = placed.every((b) => !overlaps(b, box))
          && dots.every(([dx, dy], other) => other === id || !overlaps(box, { x: dx - radius, y: dy - radius, w: 2 * radius, h: 2 * radius }));
        if (!free || box.x + box.w > g.ex(header.width - 1)) continue;
        placed.push(box);
        view.labels.push({ id, text });
        ctx.strokeStyle = "rgba(255,255,255,0.9)";
        ctx.lineWidth = 3 * g.ratio;
        ctx.strokeText(text, box.x, py);
        ctx.fillStyle = COLOURS.ink;
        ctx.fillText(text, box.x, py);
        break;
      }
    });
  }

  function overlaps(a, b) {
    return a.x < b.x + b.w && b.x < a.x + a.w && a.y < b.y + b.h && b.y < a.y + a.h;
  }

  // ---- --explain: the clicked agent's candidate cells, coloured by cost ------------------
  function explanation(frame) {
    const all = frame.explain;
    if (!all || view.selected === null) return null;
    return all[view.selected] || null;
  }

  function costColour(cost, lo, hi) {
    if (cost === null) return "rgba(60,60,60,0.55)";  // an infinite cost: never taken
    const t = hi > lo ? (cost - lo) / (hi - lo) : 0;  // 0 cheapest (green) .. 1 dearest (red)
    return `hsla(${Math.round(120 * (1 - t))}, 75%, 48%, 0.55)`;
  }

  function costRange(e) {
    const finite = e.cost.filter((c, i) => c !== null && !e.blocked[i]);
    return finite.length ? [Math.min(...finite), Math.max(...finite)] : [0, 0];
  }

  function drawExplainCells(ctx, g, frame) {
    const e = explanation(frame);
    if (!e) return;
    const [lo, hi] = costRange(e);
    e.cells.forEach(([x, y], i) => {
      ctx.fillStyle = e.blocked[i] ? "rgba(120,120,120,0.35)" : costColour(e.cost[i], lo, hi);
      ctx.fillRect(g.ex(x), g.ey(y + 1), g.cell, g.cell);
      if (e.chosen[0] === x && e.chosen[1] === y) {
        ctx.strokeStyle = "#111111";
        ctx.lineWidth = 2 * g.ratio;
        ctx.strokeRect(g.ex(x) + g.ratio, g.ey(y + 1) + g.ratio, g.cell - 2 * g.ratio, g.cell - 2 * g.ratio);
      }
    });
  }

  function selectAt(event) {
    const g = view.layout;
    const frame = view.frame;
    if (!g || !frame) return;
    const [x, y] = g.cellAt(event.offsetX * g.ratio, event.offsetY * g.ratio);
    let best = null;
    let bestD = Infinity;
    frame.positions.forEach(([ax, ay], id) => {
      const d = (ax - x) ** 2 + (ay - y) ** 2;
      if (d < bestD) { best = id; bestD = d; }
    });
    selectAgent(bestD <= 4 ? best : null);
  }

  function agentAt(event) {
    const g = view.layout;
    const frame = view.frame;
    if (!g || !frame) return null;
    const px = event.offsetX * g.ratio;
    const py = event.offsetY * g.ratio;
    let best = null;
    let bestD = Infinity;
    frame.positions.forEach(([x, y], id) => {
      const d = Math.hypot(g.cx(x) - px, g.cy(y) - py);
      if (d < bestD) { best = id; bestD = d; }
    });
    return bestD <= Math.max(g.cell * 0.9, 8 * g.ratio) ? best : null;
  }

  function showTip(event) {
    const tip = $("#tip");
    const id = agentAt(event);
    if (id === null) { tip.hidden = true; return; }
    const frame = view.frame;
    const [x, y] = frame.positions[id];
    const presence = own(frame.presence, view.header.agents[id].name);
    const [seen] = seenText(id, frame);
    const camera = seen && seen !== "not seen" ? `seen at (${seen})` : seen;
    setText(tip, [robotLabel(id), roleText(frame, id), `cell (${x}, ${y})`, camera, presence].filter(Boolean).join(" · "));
    tip.style.left = `${event.offsetX + 14}px`;
    tip.style.top = `${event.offsetY + 14}px`;
    tip.hidden = false;
  }

  function selectAgent(id) {
    view.selected = id;
    requestDraw();
  }

  function fmt(value) {
    return value === null ? "∞" : value.toFixed(3);
  }

  function updateExplain(frame) {
    const card = $("#explain");
    const e = explanation(frame);
    card.hidden = view.selected === null;
    if (card.hidden) return;
    const head = $("#explain-head");
    const table = $("#explain-terms");
    table.textContent = "";
    if (!e) {
      head.textContent = frame.explain
        ? `${robotLabel(view.selected)}: no decision this cycle`
        : `${robotLabel(view.selected)}: this trace has no explanations (record it with --explain)`;
      return;
    }
    head.textContent = `${robotLabel(view.selected)} · ${e.strategy} · chose (${e.chosen[0]}, ${e.chosen[1]}): ${e.why}`;
    const names = Object.keys(e.terms);
    const seen = Object.keys(e.measures || {});
    const row = (cells, tag) => {
      const tr = document.createElement("tr");
      for (const text of cells) {
        const td = document.createElement(tag);
        td.textContent = text;
        tr.appendChild(td);
      }
      table.appendChild(tr);
      return tr;
    };
    const header = row(["cell", "cost", ...names, ...seen], "th");
    seen.forEach((_, j) => header.children[2 + names.length + j].classList.add("measure"));
    const [lo, hi] = costRange(e);
    e.cells.forEach(([x, y], i) => {
      const tr = row([`(${x}, ${y})`, e.blocked[i] ? "blocked" : fmt(e.cost[i]),
        ...names.map((n) => fmt(e.terms[n][i])), ...seen.map((m) => fmt(e.measures[m][i]))], "td");
      tr.className = "candidate";
      if (e.chosen[0] === x && e.chosen[1] === y) tr.classList.add("chosen");
      if (e.blocked[i]) tr.classList.add("blocked");
      tr.firstChild.style.background = e.blocked[i] ? "" : costColour(e.cost[i], lo, hi);
    });
  }

  // ---- the side panel ---------------------------------------------------------------------
  function updatePanel() {
    const frame = view.frame;
    $("#cycle").textContent = String(frame.step);
    $("#max-steps").textContent = String(view.header.max_steps);
    $("#agent-count").textContent = String(frame.positions.length);
    for (const role of ["catcher", "escapee", "chain"]) {
      const count = frame.roles.filter((r) => r === role).length;
      $(`.count[data-role="${role}"]`).textContent = String(count);
    }
    setText($("#drops"), feedText());
    showClock();
    updateTimeline();
    updateRobots(frame);
    updateExplain(frame);
    showTrap(frame);
    showResult();
  }

  // The live feed's counters, in words.
  function feedText() {
    if (view.mode !== "live") return `a recorded game of ${replay.frames.length - 1} cycles`;
    const updates = `${view.received} ${view.received === 1 ? "update" : "updates"} received`;
    return feedCycles(updates) + droppedText();
  }

  function feedCycles(updates) {
    if (!view.skipped) return `${updates}, every cycle drawn`;
    if (view.dropped) return `${updates}; ${view.skipped} cycles were not drawn one by one`;
    return `${updates}; ${view.skipped} cycles were not drawn one by one (from before this page `
      + "opened, or too fast to show), but every catch of theirs is in the timeline";
  }

  // Events of the early game that the coordinator's history had no room for.
  function droppedText() {
    if (!view.dropped) return "";
    const events = view.dropped === 1 ? "1 event" : `${view.dropped} events`;
    return `; ${events} of the early game (missed moves first) were too many for the `
      + "coordinator's history and are not in the timeline or the missed counts";
  }

  // Elapsed time from the coordinator's start; for a paced game, the time left at most.
  function showClock() {
    const header = view.header;
    const box = $("#clock");
    if (!header || view.mode !== "live" || !isFinite(header.started)) { setText(box, ""); return; }
    const now = view.result ? view.endedAt : Date.now() / 1000;
    const elapsed = Math.max(0, now - header.started);
    const parts = [`${view.result ? "played for" : "elapsed"} ${duration(elapsed)}`];
    const left = header.max_steps - view.frame.step;
    if (!view.result && header.rate > 0) {
      parts.push(`at most ${duration(left / header.rate)} left (${left} cycles at ${header.rate} a second)`);
    } else if (!view.result && header.hardware && view.frame.step > 0) {
      parts.push(`about ${duration((left * elapsed) / view.frame.step)} left at the robots' pace, if no catch ends it sooner`);
    }
    setText(box, parts.join(" · "));
  }

  function duration(seconds) {
    const s = Math.round(seconds);
    const hours = Math.floor(s / 3600);
    const mm = String(Math.floor((s % 3600) / 60)).padStart(hours ? 2 : 1, "0");
    const ss = String(s % 60).padStart(2, "0");
    return hours ? `${hours}:${mm}:${ss}` : `${mm}:${ss}`;
  }

  function showTrap(frame) {
    // the server marks a game that loops between two states ("trap", docs/rules.md §1)
    const box = $("#trap");
    const trapped = frame.trap !== undefined && frame.trap !== null;
    box.hidden = !trapped;
    if (trapped) setText(box, `trapped: the game has looped between two states since cycle ${frame.trap}`);
  }

  function showStrategies(header) {
    const p = header.params;
    $("#strategies").textContent =
      `${header.width}×${header.height} · D ${header.diameter} · escapee ${p.escapee} · chain ${p.chain} · catch by ${p.catch_by} · seed ${header.seed}`;
    $("#pace").textContent = paceText(header);
  }

  // A live game's pace, from its header: the coordinator's --rate, or the robots' own.
  function paceText(header) {
    if (typeof header.rate !== "number") return "";
    const limit = header.rate > 0 ? `at most ${header.rate} cycles/s` : "";
    if (header.hardware) return limit ? `the robots set the pace (${limit})` : "the robots set the pace";
    return limit || "as fast as possible";
  }

  let renderedEvents = 0;
  function resetTimeline() {
    $("#timeline").textContent = "";
    renderedEvents = 0;
  }

  function updateTimeline() {
    const events = view.timeline;
    if (events.length === renderedEvents) return;
    if (events.length < renderedEvents) resetTimeline();
    const list = $("#timeline");
    const fragment = document.createDocumentFragment();
    const from = Math.max(renderedEvents, events.length - TIMELINE_MAX);
    for (let i = events.length - 1; i >= from; i -= 1) fragment.append(timelineItem(events[i]));
    list.prepend(fragment);  // newest first
    while (list.children.length > TIMELINE_MAX) list.lastChild.remove();
    renderedEvents = events.length;
  }

  // One name for a robot everywhere: its name, and its id beside it where there is room.
  function robotName(id) {
    const agent = view.header.agents[id];
    return agent ? agent.name : `#${id}`;
  }

  function robotLabel(id) {
    const name = robotName(id);
    return name === String(id) ? name : `${name} (id ${id})`;
  }

  // A role in words; a chain member's place in the chain, and whether it is an end.
  function roleText(frame, id) {
    const role = frame.roles[id];
    const place = frame.chain.indexOf(id);
    if (role !== "chain" || place < 0) return role;
    const end = place === 0 || place === frame.chain.length - 1 ? ", end" : "";
    return `chain ${place + 1}/${frame.chain.length}${end}`;
  }

  function timelineItem(event) {
    const item = document.createElement("li");
    item.className = event.kind;
    Object.assign(item.dataset, { step: event.step, kind: event.kind, by: event.by, caught: event.caught });
    const at = document.createElement("span");
    at.className = "at";
    at.textContent = `cycle ${event.step}`;
    const what = event.kind === "catch"
      ? `${robotName(event.by)} caught ${robotName(event.caught)}`
      : `rejected: ${robotName(event.by)} → ${robotName(event.caught)} (${event.reason || "?"})`;
    item.append(at, document.createTextNode(what));
    return item;
  }

  const ROBOT_COLUMNS = ["name", "role", "cell", "seen", "presence", "missed", "decision", "link"];
  function buildRobotRows(header) {
    const body = $("#robots tbody");
    body.textContent = "";
    for (const agent of header.agents) {
      const row = document.createElement("tr");
      row.dataset.agentId = String(agent.id);
      for (const column of ROBOT_COLUMNS) row.append(el("td", "", column));
      row.querySelector(".name").append(el("span", agent.name), " ", el("span", String(agent.id), "id"));
      body.append(row);
    }
  }

  function setText(element, text, className) {
    if (element.textContent !== text) element.textContent = text;
    if (className !== undefined && element.className !== className) element.className = className;
  }

  // A robot's link in a few words (the whole report in the cell's tooltip).
  function linkText(health) {
    if (health === undefined) return "";
    if (health === null || typeof health !== "object") return String(health);
    const parts = [];
    if (health.unreachable === true) parts.push("unreachable");
    if (typeof health.sent === "number" && typeof health.acked === "number") {
      parts.push(`${health.acked}/${health.sent} acked`);
    }
    for (const key of ["retries", "failures", "moves_failed", "restarts"]) {
      if (typeof health[key] === "number" && health[key] > 0) parts.push(`${health[key]} ${key.replace("_", " ")}`);
    }
    if (parts.length) return parts.join(", ");
    return Object.entries(health).filter(([, v]) => v !== 0 && v !== false && v !== "")
      .map(([k, v]) => `${k} ${v}`).join(", ") || "ok";
  }

  function linkTitle(health) {
    if (health === null || typeof health !== "object") return "";
    return Object.entries(health).map(([k, v]) => `${k}: ${v}`).join("\n");
  }

  const OPTIONAL_COLUMNS = { presence: "presence", decision_ms: "decision", link_health: "link" };
  function showOptionalColumns(frame) {
    // a trace has no presence, timings or link health: their columns appear once a frame does
    const table = $("#robots");
    for (const [key, column] of Object.entries(OPTIONAL_COLUMNS)) {
      if (frame[key] && !table.classList.contains(`has-${column}`)) table.classList.add(`has-${column}`);
    }
  }

  function updateRobots(frame) {
    showOptionalColumns(frame);
    const rows = $("#robots tbody").children;
    const presence = frame.presence || {};
    const decision = frame.decision_ms || {};
    const link = frame.link_health || {};
    view.header.agents.forEach((agent, id) => {
      const row = rows[id];
      if (!row) return;
      const role = frame.roles[id];
      if (row.dataset.role !== role) row.dataset.role = role;
      const [x, y] = frame.positions[id];
      const [, c2, c3, seen, c4, c5, c6, c7] = row.children;
      const [where, how] = seenText(id, frame);
      setText(seen, where, `seen ${how}`);
      setText(c2, roleText(frame, id));
      setText(c3, `${x}, ${y}`);
      row.dataset.x = String(x);
      row.dataset.y = String(y);
      const here = own(presence, agent.name) || "";
      setText(c4, here, `presence ${here}`);
      setText(c5, String(view.missed[id] || 0));
      setText(c6, own(decision, agent.name) !== undefined ? `${decision[agent.name].toFixed(1)} ms` : "");
      const report = own(link, agent.name);
      const health = linkText(report);
      setText(c7, health, `link link-${health.split(/[ ,]/)[0]}`);
      if (c7.title !== linkTitle(report)) c7.title = linkTitle(report);
    });
  }

  function showResult() {
    const box = $("#result");
    const result = view.result;
    if (!result) { box.hidden = true; return; }
    box.hidden = false;
    box.dataset.finished = String(result.finished);
    box.classList.toggle("unfinished", !result.finished);
    const head = result.finished
      ? `Game over: chain complete, Tc = ${result.steps}`
      : `Game over: not finished after ${result.steps} cycles`;
    const parts = [
      `${(result.catches || []).length} catches`,
      `${(result.rejected_catches || []).length} rejected`,
      `${result.missed_moves || 0} missed moves`,
    ].join(" · ");
    const order = (result.chain_order || []).map(robotName).join(" – ");
    const shown = JSON.stringify([head, parts, order]);
    if (box.dataset.shown === shown) return;
    box.dataset.shown = shown;
    box.replaceChildren(el("h2", head), el("div", parts));
    if (order) box.append(el("div", `chain ${order}`, "muted small"));
  }

  // An element with its text (never markup) and class.
  function el(tag, text, className) {
    const element = document.createElement(tag);
    element.textContent = text;
    if (className) element.className = className;
    return element;
  }

  function setStatus(text, kind) {
    const status = $("#status");
    status.textContent = text;
    status.className = `pill ${kind}`;
  }

  // ---- start ------------------------------------------------------------------------------
  async function start() {
    wireReplayControls();
    $("#game").addEventListener("change", (e) => { view.game = e.target.value; connectLive(view.game); });
    window.addEventListener("resize", requestDraw);
    $("#arena").addEventListener("click", selectAt);
    $("#arena").addEventListener("mousemove", showTip);
    $("#arena").addEventListener("mouseleave", () => { $("#tip").hidden = true; });
    setInterval(showClock, 1000);
    const info = await (await fetch("/api/info")).json();
    view.mode = info.mode;
    $("#mode").textContent = info.mode;
    if (info.mode === "replay") await loadReplay(); else connectLive(null);
  }

  window.chaincatch = {
    get state() { return view.frame; },
    view,
    replay,
    seek: seekCycle,
    select: selectAgent,
    play,
    pause,
    ready: start().catch((error) => {
      view.error = String(error);
      setStatus(view.error, "bad");
    }),
  };
})();
