"""An agent command (standard library only) that answers init and reset as the protocol says and
every plan request with one malformed reply, chosen by argv[1]."""

import json
import sys


def plan_reply(rid, actions, extra=""):
    return '{"type":"plan","id":' + str(rid) + ',"actions":' + actions + extra + "}"


def array(shape, dtype="<i8"):
    return '{"__ndarray__":"","dtype":"' + dtype + '","shape":[' + shape + "]}"


BAD = {
    "deep": lambda i: plan_reply(i, "[" * 10000 + "]" * 10000),
    "shape-inf": lambda i: plan_reply(i, array("1e999")),
    "shape-2**64": lambda i: plan_reply(i, array(str(2**64))),
    "shape-product": lambda i: plan_reply(i, array("65536,65536,65536")),
    "dtype-object": lambda i: plan_reply(i, array("0", "|O")),
    "ragged": lambda i: plan_reply(i, "[[1,2],[3]]"),
    "huge-int": lambda i: plan_reply(i, f"[{2**70}]"),
    "nan": lambda i: plan_reply(i, "[NaN]"),
    "not-an-object": lambda i: "[1, 2, 3]",
    "stale-id": lambda i: plan_reply(i - 1, "[1]"),
    "no-id": lambda i: '{"type":"plan","actions":[1]}',
    "oversized": lambda i: plan_reply(i, "[1]", ',"pad":"' + "x" * (1 << 17) + '"'),
}
mode = sys.argv[1]
for line in sys.stdin:
    msg = json.loads(line)
    if msg["type"] == "init":
        reply = json.dumps({"type": "ready", "id": msg["id"]})
    elif msg["type"] == "reset":
        reply = json.dumps({"type": "ok", "id": msg["id"]})
    elif msg["type"] == "plan":
        reply = BAD[mode](msg["id"])
    else:
        break
    sys.stdout.write(reply + "\n")
    sys.stdout.flush()
