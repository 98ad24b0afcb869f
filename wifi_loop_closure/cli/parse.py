"""`wifi-lc parse --format airodump-csv|iw|nmcli|iwlist FILE`: check what the scanner would read.

stdout: one JSON object per fingerprint (one line each): source, stamp, access_points
(bssid, ssid, rssi_dbm, frequency_mhz, age_s; age -1 = unknown) and skipped (count by
reason). stderr: warnings, then one summary line with the total of skipped entries.
So `wifi-lc parse ... | jq` sees only JSON.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from pathlib import Path

from wifi_loop_closure.cli.errors import CliError

FORMATS = ("airodump-csv", "iw", "nmcli", "iwlist")
STAMPS = ("auto", "last-seen", "mtime", "now")


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "parse",
        help="parse airodump-ng CSV, iw, nmcli or iwlist scan output; print fingerprints as JSON",
        description="Parse what a scanner back end reads and print each fingerprint as one "
        "JSON line (source, stamp, access_points, skipped); warnings and the "
        "number of skipped entries go to stderr.",
    )
    p.add_argument(
        "--format",
        required=True,
        choices=FORMATS,
        help="airodump-csv: a CSV of 'airodump-ng --output-format csv' (several "
        "concatenated dumps give several lines); iw: output of "
        "'iw dev <iface> scan' or 'scan dump'; nmcli: output of 'nmcli -t -f "
        "BSSID,SSID,CHAN,FREQ,SIGNAL dev wifi list' (SIGNAL %% -> dBm as "
        "NetworkManager maps it); iwlist: output of 'iwlist <iface> scan'",
    )
    p.add_argument("file", metavar="FILE", help="file to read, or - for stdin")
    p.add_argument(
        "--params",
        metavar="YAML",
        help="ROS 2 params file for the defaults below (fingerprint.max_age_s, "
        "scanner.tz, scanner.channel_numbering)",
    )
    p.add_argument(
        "--max-age-s",
        type=float,
        default=None,
        help="drop APs heard longer than this before the stamp (default: fingerprint.max_age_s)",
    )
    p.add_argument("--all", action="store_true", help="keep every AP, whatever its age")
    p.add_argument(
        "--stamp",
        choices=STAMPS,
        default="auto",
        help="airodump-csv: last-seen (default; the newest 'Last time seen'), "
        "mtime (the file's write time, as the live node does) or now; "
        "iw, nmcli, iwlist: mtime (default for a FILE) or now (default for "
        "stdin)",
    )
    p.add_argument(
        "--tz", default=None, help="airodump-csv: zone of 'Last time seen' (default: scanner.tz)"
    )
    p.add_argument(
        "--channel-numbering",
        choices=("auto", "6ghz"),
        default=None,
        help="airodump-csv: channel -> frequency (default: scanner.channel_numbering)",
    )
    p.add_argument(
        "--boottime-now",
        type=float,
        default=None,
        metavar="S",
        help="iw: CLOCK_BOOTTIME (s) when the output was taken, for 'last seen: "
        "...s [boottime]' ages (default: now for stdin, unknown for a FILE)",
    )
    p.set_defaults(func=run)


def _read(file: str) -> tuple[bytes, float | None]:
    """The bytes and the file's mtime (None for stdin)."""
    if file == "-":
        return sys.stdin.buffer.read(), None
    path = Path(file)
    try:
        return path.read_bytes(), path.stat().st_mtime
    except FileNotFoundError:
        raise CliError(f"file not found: {file}") from None
    except IsADirectoryError:
        raise CliError(f"{file} is a directory, not a file") from None
    except OSError as exc:
        raise CliError(f"cannot read {file}: {exc.strerror or exc}") from None


def _boottime_now() -> float | None:
    try:
        return time.clock_gettime(time.CLOCK_BOOTTIME)  # type: ignore[attr-defined]
    except (AttributeError, OSError):
        return None


def run(args: argparse.Namespace) -> int:
    from wifi_loop_closure.params import SCANNER, load_config
    from wifi_loop_closure.scanner.airodump_csv import parse_airodump_csv, split_dumps
    from wifi_loop_closure.scanner.iw_scan import parse_iw_scan
    from wifi_loop_closure.scanner.iwlist_scan import parse_iwlist_scan
    from wifi_loop_closure.scanner.nmcli_scan import parse_nmcli

    cfg = load_config(args.params, node=SCANNER)
    max_age = (
        None
        if args.all
        else (args.max_age_s if args.max_age_s is not None else cfg["fingerprint.max_age_s"])
    )
    if args.file == "-" and args.stamp == "mtime":
        raise CliError("--stamp mtime needs a FILE (stdin has no modification time)")
    if args.format != "airodump-csv" and args.stamp == "last-seen":
        raise CliError(f"--stamp last-seen is for airodump-csv; {args.format} takes mtime or now")
    data, mtime = _read(args.file)
    name = "stdin" if args.file == "-" else args.file

    if args.format == "airodump-csv":
        stamp_mode = "last-seen" if args.stamp == "auto" else args.stamp
        write_time = {"last-seen": None, "mtime": mtime, "now": time.time()}[stamp_mode]
        tz = args.tz or cfg["scanner.tz"]
        numbering = args.channel_numbering or cfg["scanner.channel_numbering"]
        try:
            results = [
                parse_airodump_csv(
                    chunk,
                    max_age_s=max_age,
                    write_time=write_time,
                    tz=tz,
                    channel_numbering=numbering,
                )
                for chunk in split_dumps(data)
            ]
        except ValueError as exc:
            raise CliError(str(exc)) from None
        if not any(_has_ap_section(r) for r in results):
            raise CliError(
                f"no airodump-ng AP section in {name} (expected a header line "
                f"'BSSID, First time seen, Last time seen, ...'); is it a CSV from "
                f"'airodump-ng --output-format csv'?"
            )
    else:
        stamp_mode = ("now" if mtime is None else "mtime") if args.stamp == "auto" else args.stamp
        stamp = mtime if stamp_mode == "mtime" else time.time()
        if args.format == "iw":
            boottime_now = args.boottime_now
            if boottime_now is None and (mtime is None or stamp_mode == "now"):
                boottime_now = _boottime_now()
            r = parse_iw_scan(data, stamp=stamp, boottime_now=boottime_now, max_age_s=max_age)
            if not r.readings and r.counters and not _has_bss_block(data):
                raise CliError(
                    f"no BSS blocks in {name}; is it the output of "
                    f"'iw dev <iface> scan' (or 'scan dump')?"
                )
        elif args.format == "nmcli":
            r = parse_nmcli(data, stamp=stamp)
            if not r.readings and r.counters and not _NMCLI_LINE.search(data):
                raise CliError(
                    f"no access point lines in {name}; is it the output of "
                    f"'nmcli -t -f BSSID,SSID,CHAN,FREQ,SIGNAL dev wifi list'?"
                )
        else:
            r = parse_iwlist_scan(data, stamp=stamp, max_age_s=max_age)
            if not r.readings and not _IWLIST_LINE.search(data):
                raise CliError(f"no cells in {name}; is it the output of 'iwlist <iface> scan'?")
        results = [r]

    out = sys.stdout
    for r in results:
        out.write(json.dumps(r.as_json_dict(), ensure_ascii=False) + "\n")
    out.flush()
    for r in results:
        for w in r.warnings:
            print(f"wifi-lc parse: warning: {w}", file=sys.stderr)
        if not r.complete and _has_ap_section(r):
            print(
                "wifi-lc parse: warning: the input ends early (a file being rewritten or a "
                "killed process); what was complete was read",
                file=sys.stderr,
            )
    skipped: dict[str, int] = {}
    for r in results:
        for k, v in r.counters.items():
            skipped[k] = skipped.get(k, 0) + v
    total = sum(skipped.values())
    detail = f" ({', '.join(f'{k}={v}' for k, v in sorted(skipped.items()))})" if total else ""
    n_ap = sum(len(r.readings) for r in results)
    print(
        f"wifi-lc parse: {len(results)} fingerprint(s), {n_ap} access point(s), "
        f"{total} skipped{detail}",
        file=sys.stderr,
    )
    return 0


def _has_ap_section(r) -> bool:
    from wifi_loop_closure.scanner.airodump_csv import NO_AP_SECTION

    return NO_AP_SECTION not in r.warnings


_BSS_LINE = re.compile(rb"^BSS\s+[0-9A-Fa-f]{2}(?::[0-9A-Fa-f]{2}){5}")
_NMCLI_LINE = re.compile(rb"(?m)^[0-9A-Fa-f]{2}(?:\\:[0-9A-Fa-f]{2}){5}:")
_IWLIST_LINE = re.compile(
    rb"Scan completed :|No scan results|Interface doesn't support scanning|"
    rb"Failed to read scan data|Cell \d+ - Address:"
)


def _has_bss_block(data: bytes) -> bool:
    return any(_BSS_LINE.match(line) for line in data.splitlines())
