"""The live 3D view (`--viz`): a small self-made page, no external scripts (works offline).

The operator's skeleton and the robot stand side by side, with close-ups of both hands and the
status line (mode, rate, latency, faults). The server is the standard library's HTTP server plus a
minimal WebSocket (RFC 6455, server-to-client text frames only) that pushes a JSON snapshot at
`push_hz`; the page's first snapshot is embedded in the HTML, so it draws at once.
The loop thread only stores a reference to its last tick (`update`), so the view costs the loop
nothing; snapshots (and the robot's forward kinematics) are computed in the server's thread.
Binds 127.0.0.1 by default.
"""

from __future__ import annotations

import base64
import contextlib
import hashlib
import json
import socket
import struct
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import numpy as np

from humdex.errors import ConfigError
from humdex.frames import JOINT_INDEX
from humdex.mocap.body_model import PARENTS

_WS_GUID = "258EAFA5-E914-47DA-95CA-C5AB0DC85B11"
_BONES = [(JOINT_INDEX[p], JOINT_INDEX[c]) for c, p in PARENTS.items() if p]
_HAND_BONES = {
    "mediapipe21": [
        (0, 1),
        (1, 2),
        (2, 3),
        (3, 4),
        (0, 5),
        (5, 6),
        (6, 7),
        (7, 8),
        (0, 9),
        (9, 10),
        (10, 11),
        (11, 12),
        (0, 13),
        (13, 14),
        (14, 15),
        (15, 16),
        (0, 17),
        (17, 18),
        (18, 19),
        (19, 20),
        (5, 9),
        (9, 13),
        (13, 17),
    ],
}


def websocket_accept(key: str) -> str:
    """The Sec-WebSocket-Accept value for a client's Sec-WebSocket-Key."""
    return base64.b64encode(hashlib.sha1((key + _WS_GUID).encode()).digest()).decode()


def websocket_frame(text: str) -> bytes:
    """One unmasked, final text frame (what a server sends)."""
    data = text.encode()
    n = len(data)
    if n < 126:
        head = struct.pack(">BB", 0x81, n)
    elif n < 1 << 16:
        head = struct.pack(">BBH", 0x81, 126, n)
    else:
        head = struct.pack(">BBQ", 0x81, 127, n)
    return head + data


class RobotSkeleton:
    """Link positions of a MuJoCo model for a qpos, and its parent-child segments."""

    def __init__(self, model) -> None:
        import mujoco

        self._mj = mujoco
        self.model = model
        self.data = mujoco.MjData(model)
        parents = model.body_parentid
        self.segments = [(int(parents[b]), b) for b in range(2, model.nbody)]

    def positions(self, qpos: np.ndarray) -> np.ndarray:
        self.data.qpos[: len(qpos)] = qpos
        self._mj.mj_kinematics(self.model, self.data)
        return self.data.xpos.copy()


def _round(a) -> list:
    return np.round(np.nan_to_num(np.asarray(a, dtype=float)), 4).tolist()


class LiveView:
    """Serve the page; call `update(tick_result)` from the loop and `start`/`stop` around it.

    `robot_qpos()` returns the robot's qpos (the simulated robot's state); without it the view
    shows the retargeted pose the loop is sending (`loop.body_retarget.last_qpos`).
    """

    def __init__(
        self,
        port: int = 8765,
        host: str = "127.0.0.1",
        loop=None,
        robot_qpos=None,
        robot_model=None,
        push_hz: float = 20.0,
    ) -> None:
        self.host, self.port = host, port
        self.loop = loop
        self.robot_qpos = robot_qpos
        self.push_hz = push_hz
        self._robot_model = robot_model
        self._robot: RobotSkeleton | None = None
        self._last = None
        self._server: ThreadingHTTPServer | None = None
        self._threads: list[threading.Thread] = []
        self._clients: list[socket.socket] = []
        self._lock = threading.Lock()
        self._halt = threading.Event()

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}/"

    def update(self, result) -> None:
        self._last = result

    # --- snapshot -------------------------------------------------------------------------
    def _robot_pose(self):
        qpos = None
        if self.robot_qpos is not None:
            qpos = self.robot_qpos()
        elif self.loop is not None:
            qpos = getattr(self.loop.body_retarget, "last_qpos", None)
        if qpos is None:
            return None
        if self._robot is None:
            model = self._robot_model
            if model is None:
                from humdex.assets import load_g1

                model = load_g1()
            self._robot = RobotSkeleton(model)
        return self._robot.positions(np.asarray(qpos, dtype=float))

    def snapshot(self) -> dict:
        r = self._last
        out: dict = {
            "mode": r.mode if r else "waiting",
            "status": "",
            "operator": None,
            "bones": _BONES,
            "robot": None,
            "robot_segments": [],
            "hands": {},
        }
        if self.loop is not None:
            faults = sum(v for k, v in self.loop.faults.counts.items() if k != "transition")
            out["status"] = self.loop.stats.status_line(out["mode"], faults, self.loop.bus.up)
        if r is not None and r.operator is not None:
            pos = r.operator.positions.copy()
            pos[~r.operator.present] = np.nan
            out["operator"] = _round(pos - np.nan_to_num(pos[JOINT_INDEX["pelvis"]]) * [1, 1, 0])
        robot = self._robot_pose()
        if robot is not None:
            root = robot[1].copy()
            out["robot"] = _round(robot - root * [1, 1, 0])
            out["robot_segments"] = self._robot.segments if self._robot is not None else []
        if r is not None:
            for side, kp in r.hands.items():
                pts = np.asarray(kp.points, dtype=float)
                out["hands"][side] = {
                    "points": _round(pts - pts[0]),
                    "bones": _HAND_BONES.get(kp.format, []),
                }
        return out

    # --- serving --------------------------------------------------------------------------
    def start(self) -> LiveView:
        view = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args) -> None:  # quiet
                pass

            def do_GET(self) -> None:  # the name is http.server's API
                if self.path.startswith("/ws"):
                    key = self.headers.get("Sec-WebSocket-Key")
                    if not key or self.headers.get("Upgrade", "").lower() != "websocket":
                        self.send_error(400, "expected a WebSocket upgrade")
                        return
                    self.send_response(101, "Switching Protocols")
                    self.send_header("Upgrade", "websocket")
                    self.send_header("Connection", "Upgrade")
                    self.send_header("Sec-WebSocket-Accept", websocket_accept(key))
                    self.end_headers()
                    self.wfile.flush()
                    with view._lock:
                        view._clients.append(self.connection)
                    view._halt.wait()  # the pusher thread writes; keep the connection open
                    self.close_connection = True
                    return
                if self.path.startswith("/state.json"):
                    body = json.dumps(view.snapshot()).encode()
                    ctype = "application/json"
                elif self.path in ("/", "/index.html"):
                    body = PAGE.replace("__INITIAL__", json.dumps(view.snapshot())).encode()
                    ctype = "text/html; charset=utf-8"
                else:
                    self.send_error(404)
                    return
                self.send_response(200)
                self.send_header("Content-Type", ctype)
                self.send_header("Content-Length", str(len(body)))
                self.send_header("Cache-Control", "no-store")
                self.end_headers()
                self.wfile.write(body)

        try:
            self._server = ThreadingHTTPServer((self.host, self.port), Handler)
        except OSError as exc:
            raise ConfigError(
                f"cannot serve the live view on {self.host}:{self.port}: "
                f"{exc.strerror or exc}; pick another --viz-port"
            ) from None
        self._server.daemon_threads = True
        self.port = self._server.server_address[1]
        self._halt.clear()
        for target, name in ((self._server.serve_forever, "viz-http"), (self._push, "viz-push")):
            t = threading.Thread(target=target, name=name, daemon=True)
            t.start()
            self._threads.append(t)
        return self

    def _push(self) -> None:
        while not self._halt.wait(1.0 / self.push_hz):
            with self._lock:
                clients = list(self._clients)
            if not clients:
                continue
            try:
                frame = websocket_frame(json.dumps(self.snapshot()))
            except Exception:  # noqa: BLE001 - a bad snapshot must not end the view
                continue
            for c in clients:
                try:
                    c.sendall(frame)
                except OSError:
                    with self._lock:
                        if c in self._clients:
                            self._clients.remove(c)

    def stop(self) -> None:
        self._halt.set()
        if self._server is not None:
            self._server.shutdown()
            self._server.server_close()
        with self._lock:
            for c in self._clients:
                with contextlib.suppress(OSError):
                    c.close()
            self._clients.clear()


PAGE = """<!doctype html>
<html><head><meta charset="utf-8"><title>humdex live</title>
<style>
 body{margin:0;background:#15171c;color:#e6e6e6;font:14px/1.4 monospace}
 #status{padding:6px 10px;background:#23262e;white-space:pre}
 .row{display:flex;gap:8px;padding:8px} canvas{background:#1d2027;border-radius:4px}
 h3{margin:4px 0;font-size:13px;color:#aaa}
</style></head><body>
<div id="status">connecting...</div>
<div class="row">
 <div><h3>operator</h3><canvas id="operator" width="460" height="520"></canvas></div>
 <div><h3>robot</h3><canvas id="robot" width="460" height="520"></canvas></div>
 <div><h3>left hand</h3><canvas id="left" width="220" height="250"></canvas>
      <h3>right hand</h3><canvas id="right" width="220" height="250"></canvas></div>
</div>
<script>
let state = __INITIAL__;
let yaw = -0.6, pitch = 0.25;
function project(p, w, h, scale, cz){
  const cy=Math.cos(yaw), sy=Math.sin(yaw), cp=Math.cos(pitch), sp=Math.sin(pitch);
  const x = p[0]*cy - p[1]*sy, y = p[0]*sy + p[1]*cy, z = p[2]-cz;
  const depth = y*cp + z*sp, up = z*cp - y*sp;
  return [w/2 + x*scale, h/2 - up*scale, depth];
}
function drawSkeleton(id, pts, segs, color, scale, cz){
  const c = document.getElementById(id), g = c.getContext('2d');
  g.clearRect(0,0,c.width,c.height);
  g.strokeStyle = '#333a46'; g.lineWidth = 1;            // floor grid
  for(let i=-5;i<=5;i++){ for(const [a,b] of [[[i/5,-1,0],[i/5,1,0]],[[-1,i/5,0],[1,i/5,0]]]){
    const p=project(a,c.width,c.height,scale,cz), q=project(b,c.width,c.height,scale,cz);
    g.beginPath(); g.moveTo(p[0],p[1]); g.lineTo(q[0],q[1]); g.stroke(); } }
  if(!pts) return;
  g.strokeStyle = color; g.lineWidth = 4; g.lineCap = 'round';
  for(const [a,b] of segs){
    const pa = pts[a], pb = pts[b]; if(!pa||!pb) continue;
    const p=project(pa,c.width,c.height,scale,cz), q=project(pb,c.width,c.height,scale,cz);
    g.beginPath(); g.moveTo(p[0],p[1]); g.lineTo(q[0],q[1]); g.stroke();
  }
}
function drawHand(id, hand){
  const c = document.getElementById(id), g = c.getContext('2d');
  g.clearRect(0,0,c.width,c.height);
  if(!hand) return;
  g.strokeStyle = '#7fd1ff'; g.lineWidth = 3;
  const P = hand.points.map(p => [c.width/2 + p[1]*1100, c.height*0.85 - p[0]*1100 - p[2]*300]);
  for(const [a,b] of hand.bones){ g.beginPath(); g.moveTo(...P[a]); g.lineTo(...P[b]); g.stroke(); }
  g.fillStyle = '#ffffff'; for(const p of P){ g.fillRect(p[0]-2,p[1]-2,4,4); }
}
function draw(){
  document.getElementById('status').textContent = state.status || ('mode ' + state.mode);
  drawSkeleton('operator', state.operator, state.bones, '#3ddc84', 230, 0.9);
  drawSkeleton('robot', state.robot, state.robot_segments, '#ff8c00', 300, 0.6);
  drawHand('left', state.hands.left); drawHand('right', state.hands.right);
}
let drag = null;
for(const id of ['operator','robot']){
  const c = document.getElementById(id);
  c.onmousedown = e => drag = [e.clientX, e.clientY];
  c.onmousemove = e => { if(drag){ yaw += (e.clientX-drag[0])*0.01; pitch += (e.clientY-drag[1])*0.01;
                                   drag=[e.clientX,e.clientY]; draw(); } };
  c.onmouseup = c.onmouseleave = () => drag = null;
}
draw();
function connect(){
  const ws = new WebSocket('ws://' + location.host + '/ws');
  ws.onmessage = m => { state = JSON.parse(m.data); draw(); };
  ws.onclose = () => setTimeout(connect, 1000);
}
connect();
</script></body></html>
"""
