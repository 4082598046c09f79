"""What serving the loop live costs a replan: paired runs of
`sbcd mpc TASK --duration 24 --rate 50 --json` without and with
`--live 127.0.0.1:0`, alternating which goes first; the live run has a
Foxglove WebSocket client on this machine subscribed to every topic (and
reading every message), as a viewer would be.

    cargo build --release -p sbcd-cli
    pip install websockets
    python3 benches/live_overhead.py [--pairs P] [--task TASK] [--flags "..."] [path/to/sbcd]

Prints, per pair and over the pairs, the median replan latency of each run
(`latency_s.median` of `--json`: the replan's shift, warm start and
solve), the ratio live / plain − 1, and what the server and the client
saw (plans served and skipped, messages and bytes received). `--flags`
adds arguments to both runs (e.g. `--real-time`). The client, the server's
threads and the loop share the machine's cores, so the figure includes
the contention a viewer on the same machine causes.
"""

import asyncio
import json
import os
import statistics
import subprocess
import sys
import threading

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


async def drain(url, seen):
    """Subscribes to every advertised channel and reads until the server closes."""
    import websockets
    async with websockets.connect(url, subprotocols=["foxglove.sdk.v1"], max_size=None) as ws:
        subscribed = set()
        try:
            async for message in ws:
                if isinstance(message, bytes):
                    seen["messages"] += 1
                    seen["bytes"] += len(message)
                    continue
                op = json.loads(message)
                if op.get("op") == "advertise":
                    new = [c["id"] for c in op["channels"] if c["id"] not in subscribed]
                    subscribed.update(new)
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions":
                                              [{"id": i, "channelId": i} for i in new]}))
        except websockets.ConnectionClosed:
            pass


def mpc(sbcd, task, extra, live):
    args = [sbcd, "mpc", task, "--duration", "24", "--rate", "50", "--json", *extra]
    if live:
        args += ["--live", "127.0.0.1:0"]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    seen = {"messages": 0, "bytes": 0}
    stderr, stdout = [], []
    reader = threading.Thread(target=lambda: stdout.append(proc.stdout.read()))
    reader.start()
    client = None
    for line in proc.stderr:
        stderr.append(line)
        if live and client is None and "live: serving ws://" in line:
            url = line.split()[2]
            client = threading.Thread(target=lambda: asyncio.run(drain(url, seen)))
            client.start()
    reader.join()
    proc.wait()
    if client is not None:
        client.join()
    if proc.returncode not in (0, 3):
        sys.exit(f"sbcd failed ({proc.returncode}): {''.join(stderr)[-2000:]}")
    result = json.loads(stdout[0])
    served = [line for line in stderr if line.startswith("live: served")]
    return result["latency_s"]["median"], result["latency_s"]["p99"], seen, served


def main():
    args = sys.argv[1:]
    pairs, task, flags = 11, os.path.join(ROOT, "data", "tasks", "walk.json"), []
    for name in ("--pairs", "--task", "--flags"):
        if name in args:
            i = args.index(name)
            value = args[i + 1]
            del args[i:i + 2]
            if name == "--pairs":
                pairs = int(value)
            elif name == "--task":
                task = os.path.abspath(value)
            else:
                flags = value.split()
    sbcd = args[0] if args else os.path.join(ROOT, "target", "release", "sbcd")
    plain, live, ratios = [], [], []
    for p in range(pairs):
        order = (False, True) if p % 2 == 0 else (True, False)
        runs = {on: mpc(sbcd, task, flags, on) for on in order}
        (a, a99, _, _), (b, b99, seen, served) = runs[False], runs[True]
        plain.append(a)
        live.append(b)
        ratios.append(b / a - 1.0)
        print(f"pair {p}: median latency {1e3 * a:.3f} ms plain, {1e3 * b:.3f} ms live "
              f"({100 * (b / a - 1):+.1f}%); p99 {1e3 * a99:.2f} / {1e3 * b99:.2f} ms; "
              f"client got {seen['messages']} messages, {seen['bytes'] / 1e6:.1f} MB; "
              f"{served[0].strip() if served else 'no summary'}", flush=True)
    pct = [100 * r for r in ratios]
    print(f"live over plain, {pairs} pairs: median {statistics.median(pct):+.1f}%, "
          f"mean {statistics.mean(pct):+.1f}%, range {min(pct):+.1f}% to {max(pct):+.1f}%")
    print(f"median of the median latencies: {1e3 * statistics.median(plain):.3f} ms plain, "
          f"{1e3 * statistics.median(live):.3f} ms live")


if __name__ == "__main__":
    main()
