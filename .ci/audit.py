"""Known vulnerabilities of the locked dependencies, with a plain count of what was really audited.

Runs pip-audit on backend/requirements.lock (JSON output) and prints how many packages were
audited, how many could not be (pip-audit's skip reasons), and every vulnerability found.
Exit codes: 0 every package audited and none vulnerable; 1 vulnerabilities found;
2 nothing (or not everything) could be audited: the audit did not run as a check, and says so.
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections import Counter
from pathlib import Path

LOCK = Path("backend/requirements.lock")


def main() -> int:
    run = subprocess.run(
        [sys.executable, "-m", "pip_audit", "-r", str(LOCK), "--no-deps", "--disable-pip",
         "--progress-spinner", "off", "-f", "json"],
        capture_output=True, text=True, timeout=600,
    )
    try:
        deps = json.loads(run.stdout)["dependencies"]
    except (ValueError, KeyError):
        print(f"audit: NOT RUN: pip-audit gave no report (exit {run.returncode}): {run.stderr.strip()[-300:]}")
        return 2
    skipped = [d for d in deps if "skip_reason" in d]
    audited = [d for d in deps if "skip_reason" not in d]
    vulnerable = [d for d in audited if d.get("vulns")]
    print(f"audit: {len(audited)} of {len(deps)} locked packages audited, {len(vulnerable)} with known vulnerabilities")
    for d in vulnerable:
        ids = ", ".join(v["id"] for v in d["vulns"])
        print(f"audit: VULNERABLE {d['name']}=={d['version']}: {ids}")
    if skipped:
        reasons = Counter(d["skip_reason"].split(":")[0] for d in skipped)
        for reason, n in reasons.most_common():
            print(f"audit: {n} not audited: {reason}")
    if vulnerable:
        return 1
    if skipped:
        print("audit: NOT A PASS: the vulnerability service answered for "
              f"{len(audited)} of {len(deps)} packages; the rest were not checked")
        return 2
    print("audit: ok")
    return 0


if __name__ == "__main__":
    sys.exit(main())
