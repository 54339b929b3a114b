#!/usr/bin/env python3
"""Every CTest test that runs doctest cases by --test-case filter selects at least one case.

doctest passes when a filter matches nothing (a comma splits a filter in two), so a renamed
case would leave a test that cannot fail. Usage: check_filters.py CTEST BUILD_DIR
"""
import json
import re
import subprocess
import sys

ctest, build = sys.argv[1], sys.argv[2]
listing = subprocess.run([ctest, "--test-dir", build, "--show-only=json-v1"], capture_output=True, text=True, check=True)
empty, checked = [], 0
for test in json.loads(listing.stdout)["tests"]:
    command = test.get("command") or []
    if test["name"] == "test_filters" or not any(a.startswith("--test-case=") for a in command):
        continue
    checked += 1
    out = subprocess.run(command + ["--list-test-cases"], capture_output=True, text=True).stdout
    found = re.search(r"passing the current filters: (\d+)", out)
    if not found or found.group(1) == "0":
        empty.append(f"{test['name']}: {' '.join(a for a in command[1:] if a.startswith('--test-case='))}")
for line in empty:
    print(f"test {line} selects no test case", file=sys.stderr)
print(f"{checked} filtered tests, {len(empty)} selecting nothing")
sys.exit(1 if empty else 0)
