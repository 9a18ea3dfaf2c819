#!/usr/bin/python3
"""A second relightd on a taken port refuses to start (issue #16).

gRPC enables SO_REUSEPORT by default, so a second server used to bind the
same port and the kernel split new connections between the two; a client saw
"unknown scene" on every other request. Starts relightd on a free port, starts
a second one with --listen on that port and its own database (the same
database is refused earlier, by the cache's lock file), and checks that the second exits
non-zero within seconds naming the address, and that every new connection
still reaches the first, which then stops cleanly.
"""
import argparse
import os
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "support"))
from relightd_process import Relightd  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--relightd", required=True)
    args = ap.parse_args()
    import grpc

    with tempfile.TemporaryDirectory(prefix="relight-port-") as tmp:
        first = Relightd(args.relightd, f"{tmp}/first.db")
        try:
            second = subprocess.Popen([args.relightd, f"--listen={first.address}",
                                       f"--db={tmp}/second.db"],
                                      stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                      stderr=subprocess.PIPE, text=True)
            try:
                # Generous for a loaded 2-core machine; it takes well under a second.
                _, err = second.communicate(timeout=20)
            except subprocess.TimeoutExpired:
                second.kill()
                _, err = second.communicate()
                raise SystemExit(f"second relightd still running after 20 s on the taken "
                                 f"port {first.address}:\n{err}")
            want = f"cannot listen on {first.address}: address already in use"
            assert second.returncode != 0, f"second relightd exited 0:\n{err}"
            assert want in err, f"no '{want}' in:\n{err}"

            # ListScenes with an empty request, sent raw: each call on its own
            # channel, so each is a new TCP connection the kernel must route.
            for i in range(6):
                with grpc.insecure_channel(
                        first.address,
                        options=[("grpc.use_local_subchannel_pool", 1)]) as channel:
                    grpc.channel_ready_future(channel).result(timeout=10)
                    call = channel.unary_unary("/relight.v1.Relight/ListScenes")
                    call(b"", timeout=10)
        finally:
            code = first.stop(timeout=30)
        if code != 0:
            raise SystemExit(f"first relightd exited {code} after SIGTERM")
    print("1 passed, 0 failed")


if __name__ == "__main__":
    main()
