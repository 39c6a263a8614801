"""What scripts/gpu_wheels.sh carries, from pip's --report of two resolutions (the image's packages; what the
check needs). Run by that script; prints to stdout.

  pins WORK OVER_IMAGE   the pins of the second resolution: the image's packages at the image's versions (but for
                         OVER_IMAGE, left unpinned), everything else at requirements/constraints.txt's versions
  carry WORK LEFT_OUT    "NAME==VERSION URL" of each package the check needs that the image lacks or has at
                         another version, but for LEFT_OUT; says on stderr which stand over one of the image's own
"""

from __future__ import annotations

import json
import re
import sys


def normalised(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def report_packages(path: str) -> dict[str, tuple[str, str, str]]:
    """{normalised name: (name, version, download url)} of a pip --report."""
    with open(path, encoding="utf-8") as handle:
        items = json.load(handle)["install"]
    return {normalised(i["metadata"]["name"]): (i["metadata"]["name"], i["metadata"]["version"],
                                                i["download_info"]["url"]) for i in items}


def pins(work: str, over_image: set[str]) -> None:
    image = report_packages(f"{work}/image.json")
    for key, (name, version, _) in image.items():
        if key not in over_image:
            print(f"{name}=={version}")
    with open("requirements/constraints.txt", encoding="utf-8") as handle:
        for line in handle:
            pin = line.split("#")[0].strip()
            key = normalised(re.split(r"[=<>!~ ;]", pin)[0]) if pin else ""
            if pin and key not in image and key not in over_image:
                print(pin)


def carry(work: str, left_out: set[str]) -> None:
    image, need = report_packages(f"{work}/image.json"), report_packages(f"{work}/need.json")
    with open("requirements/gpu-image-names.txt", encoding="utf-8") as handle:
        named = {normalised(name) for line in handle if not line.startswith("#") for name in line.split()}
    for key, (name, version, url) in sorted(need.items()):
        if key in left_out or (key in image and image[key][1] == version):
            continue
        if key in named:
            was = f"the image's {image[key][1]}" if key in image else "the image's own, of another version"
            print(f"gpu_wheels: carried over {was}: {name} {version}", file=sys.stderr)
        print(f"{name}=={version} {url}")


if __name__ == "__main__":
    command, work, names = sys.argv[1], sys.argv[2], {normalised(n) for n in sys.argv[3].split()}
    {"pins": pins, "carry": carry}[command](work, names)
