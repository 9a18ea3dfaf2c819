"""A relightd process for the Python tests: started on 127.0.0.1:0 with the
given database, its port read from the "listening on ... (port N," log line,
its log drained (and kept) so the server never blocks on a full pipe, and
stopped with SIGTERM, which must exit 0 (graceful shutdown)."""
import re
import signal
import subprocess
import sys
import threading


class Relightd:
    def __init__(self, binary, db, extra=()):
        self.proc = subprocess.Popen([binary, "--listen=127.0.0.1:0", f"--db={db}", *extra],
                                     stderr=subprocess.PIPE, text=True)
        self.log = []
        self.port = None
        for line in self.proc.stderr:
            self.log.append(line)
            m = re.search(r"listening on .* \(port (\d+),", line)
            if m:
                self.port = int(m.group(1))
                break
        if self.port is None:
            print("".join(self.log), file=sys.stderr)
            raise SystemExit("relightd did not start")
        threading.Thread(target=lambda: [self.log.append(l) for l in self.proc.stderr],
                         daemon=True).start()
        self.address = f"127.0.0.1:{self.port}"

    def stop(self, timeout=60):
        """SIGTERM; returns the exit code (printing the log if it is not 0)."""
        self.proc.send_signal(signal.SIGTERM)
        code = self.proc.wait(timeout=timeout)
        if code != 0:
            print("".join(self.log), file=sys.stderr)
        return code
