// Counters inside the page of bench_app.py (added with playwright's add_init_script).
// viser's client receives the websocket in a Web Worker, which posts decoded
// "message_batch"es to the page; the page queues scene messages and applies them
// in its render loop (one drain per frame). window.__bench.read() returns the counts.
(() => {
  const B = (window.__bench = {});
  B.reset = () => {
    B.t0 = performance.now();
    B.frames = 0; B.batches = 0; B.messages = 0; B.sceneMessages = 0;
    B.backboneMessages = 0; B.distinct = 0; B.polls = 0;
    B.arrivals = []; B.changes = []; B.keys = []; B.guiSends = [];
    B.longTasks = 0; B.longTaskMs = 0; B.longestTask = 0;
  };
  B.reset();
  B.lastPoints = null; B.lastSig = null;
  B.read = () => ({
    elapsed_ms: performance.now() - B.t0, frames: B.frames, batches: B.batches,
    messages: B.messages, scene_messages: B.sceneMessages,
    backbone_messages: B.backboneMessages, distinct: B.distinct, polls: B.polls,
    arrivals: B.arrivals.slice(0, 4000), changes: B.changes.slice(0, 4000),
    keys: B.keys.slice(0, 1000), gui_sends: B.guiSends.slice(0, 1000), hidden: document.hidden,
    long_tasks: B.longTasks, long_task_ms: B.longTaskMs, longest_task_ms: B.longestTask,
  });
  // Key presses: when the browser created the event and when the page's JS got to handle it
  // (epoch milliseconds, comparable with the server's time.time()).
  document.addEventListener("keydown", (e) => {
    const origin = performance.timeOrigin;
    B.keys.push({ created: origin + e.timeStamp, handled: origin + performance.now() });
  }, true);
  // Long tasks (> 50 ms) on the page's main thread: rendering, React, message handling.
  try {
    new PerformanceObserver((list) => {
      for (const e of list.getEntries()) {
        if (e.startTime < B.t0) continue;
        B.longTasks++; B.longTaskMs += e.duration; B.longestTask = Math.max(B.longestTask, e.duration);
      }
    }).observe({ type: "longtask" });
  } catch (e) { /* no Long Tasks API */ }
  const Orig = window.Worker;
  if (Orig) {
    window.Worker = class extends Orig {
      postMessage(data, ...rest) {
        if (data && data.type === "send" && data.message && data.message.type === "GuiUpdateMessage") {
          B.guiSends.push(performance.timeOrigin + performance.now());
        }
        return super.postMessage(data, ...rest);
      }
      constructor(...args) {
        super(...args);
        this.addEventListener("message", (ev) => {
          const d = ev.data;
          if (!d || d.type !== "message_batch") return;
          B.batches++;
          for (const m of d.messages) {
            B.messages++;
            if (m.type === "SceneNodeUpdateMessage") {
              B.sceneMessages++;
              if (m.name === "/arm/backbone" && m.updates && "points" in m.updates) {
                B.backboneMessages++;
                B.arrivals.push(performance.now());
              }
            }
          }
        });
      }
    };
  }
  const poll = () => {
    B.polls++;
    const tree = window.__viserSceneTree;
    if (!tree) return;
    const node = tree.getState()["/arm/backbone"];
    const pts = node && node.message && node.message.props && node.message.props.points;
    if (!pts || pts === B.lastPoints) return;
    B.lastPoints = pts;
    const n = pts.length;
    const sig = n ? String(pts[n - 1]) + "|" + String(pts[n - 2]) + "|" + String(pts[Math.floor(n / 2)]) : "";
    if (sig !== B.lastSig) {
      B.lastSig = sig;
      B.distinct++;
      B.changes.push(performance.now());
    }
  };
  const frame = () => { B.frames++; poll(); requestAnimationFrame(frame); };
  requestAnimationFrame(frame);
  setInterval(poll, 4);
})();
