#!/usr/bin/env bash
# Install the MBROLA synthesiser and its English (and other) diphone voices from Debian's
# contrib/non-free components, for the leave-one-voice-out lip-sync evaluation (issue 17:
# benchmarks/lipsync.py --part voices). The voices are not free software, so:
#   * contrib and non-free are enabled only for this install, in a sources file of our own
#     that is removed afterwards (the machine's sources are never edited), and the package
#     lists are refreshed again so apt sees only the original components;
#   * nothing is copied into the repository (rendered audio goes to a gitignored cache).
# Needs root. Usage: scripts/install-mbrola-voices.sh [EXTRA-VOICE-PACKAGE ...]
set -euo pipefail
voices=(mbrola mbrola-us1 mbrola-us2 mbrola-us3 mbrola-en1 "$@")
missing=()
for pkg in "${voices[@]}"; do
  dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || missing+=("$pkg")
done
[ ${#missing[@]} -eq 0 ] && { echo "MBROLA voices already installed: ${voices[*]}"; exit 0; }
if [ "$(id -u)" -ne 0 ]; then
  echo "missing MBROLA packages (run as root to install): ${missing[*]}" >&2
  exit 1
fi
# The suite and mirror of the machine's own main component (deb822 or one-line format).
suite=$(. /etc/os-release && echo "${VERSION_CODENAME:?no VERSION_CODENAME in /etc/os-release}")
mirror=http://deb.debian.org/debian
extra=/etc/apt/sources.list.d/mpeg4fa-mbrola-contrib-non-free.sources
restore() {
  rm -f "$extra"
  apt-get update -qq || true
}
trap restore EXIT
cat > "$extra" <<SOURCES
Types: deb
URIs: $mirror
Suites: $suite
Components: contrib non-free
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg
SOURCES
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
echo "installed: ${missing[*]} (contrib/non-free sources removed again)"
