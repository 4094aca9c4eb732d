"""A scripted stand-in for `arena agent run` in the dashboard tests: it declares the agent's liveliness
token, drives straight at each goal it is sent (turn towards it, then forward at the paper's 0.15 m/s) and
holds on {"command": "stop"}. Given model names it answers the model selection queryable as the real agent
does (it drives the same way whichever is selected) and names the selected one in its status.
Usage: web_agent.py NAMESPACE [MODEL ...]; prints "ready", exits cleanly on SIGTERM."""

import json
import math
import sys
import threading

from wire import codecs, keys
from wire.lifecycle import Shutdown
from wire.session import open_session
from wire.subscriber import decode_json, subscribe

ns, models = sys.argv[1], sys.argv[2:]
shutdown = Shutdown()
session = open_session()
lock = threading.Lock()
state = {"pose": None, "goal": None, "model": models[0] if models else "scripted"}


def on_odom(_key, odom):
    with lock:
        state["pose"] = (odom.x, odom.y, odom.yaw)


def on_goal(_key, goal):
    with lock:
        state["goal"] = (goal.x, goal.y)


def on_control(_key, command):
    if isinstance(command, dict) and command.get("command") == "stop":
        with lock:
            state["goal"] = None
        cmd.put(codecs.encode_twist(0.0, 0.0))


def on_select(query):
    name = json.loads(query.payload.to_bytes()).get("model")
    if name in models:
        with lock:
            state["goal"], state["model"] = None, name
        reply = {"ok": True, "model": name, "hash": f"sha256:{name}", "algorithm": name.split("_")[0]}
    else:
        reply = {"ok": False, "error": f"this agent holds no model {name!r}", "models": models}
    query.reply(keys.agent_select(ns), json.dumps(reply))


cmd = session.declare_publisher(keys.cmd_vel(ns))
status = session.declare_publisher(keys.agent_status(ns))
subs = [subscribe(session, keys.odom(ns), codecs.decode_odom, on_odom),
        subscribe(session, keys.goal_pose(ns), codecs.decode_pose_stamped, on_goal),
        subscribe(session, keys.agent_control(ns), decode_json, on_control)]
selector = session.declare_queryable(keys.agent_select(ns), on_select) if models else None
alive = session.liveliness().declare_token(keys.agent_alive(ns))
print("ready", flush=True)
while not shutdown.wait(0.1):
    with lock:
        pose, goal, model = state["pose"], state["goal"], state["model"]
    status.put(json.dumps({"state": "driving" if goal else "idle", "model": "scripted", "model_name": model,
                           "models": models}))
    if pose is None or goal is None:
        continue
    error = math.remainder(math.atan2(goal[1] - pose[1], goal[0] - pose[0]) - pose[2], math.tau)
    cmd.put(codecs.encode_twist(0.15 if abs(error) < 0.3 else 0.0, max(-1.5, min(1.5, 3.0 * error))))
cmd.put(codecs.encode_twist(0.0, 0.0))
alive.undeclare()
session.close()
print("closed", flush=True)
