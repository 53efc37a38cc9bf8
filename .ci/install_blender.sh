#!/usr/bin/env bash
# Install Blender (Debian package `blender`, 3.4 on bookworm) for the Blender-based tests, with
# xvfb (the add-on's modal operator under a virtual display) and ffmpeg (MP4 previews).
# Idempotent: does nothing if they are already on PATH (or $BLENDER points to an executable).
# Always exits 0: if the installation fails the Blender tests skip themselves
# (tests/blender_support.py: requires_blender).
set -u

if [ -n "${BLENDER:-}" ] && command -v "$BLENDER" >/dev/null 2>&1; then
    echo "install_blender: using BLENDER=$BLENDER"; exit 0
fi
if command -v blender >/dev/null 2>&1 && command -v xvfb-run >/dev/null 2>&1 && command -v ffmpeg >/dev/null 2>&1; then
    echo "install_blender: already installed: $(command -v blender) ($(blender --version 2>/dev/null | head -n 1)), xvfb-run, ffmpeg"
    exit 0
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then
    if command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then
        SUDO="sudo -n"
    else
        echo "install_blender: WARNING: not root and no password-less sudo; Blender tests will be skipped" >&2
        exit 0
    fi
fi
if ! command -v apt-get >/dev/null 2>&1; then
    echo "install_blender: WARNING: apt-get not found; Blender tests will be skipped" >&2
    exit 0
fi

export DEBIAN_FRONTEND=noninteractive
start=$(date +%s)
if $SUDO env DEBIAN_FRONTEND=noninteractive apt-get update -qq \
   && $SUDO env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq blender xvfb ffmpeg \
   && command -v blender >/dev/null 2>&1; then
    echo "install_blender: installed $(blender --version 2>/dev/null | head -n 1) in $(( $(date +%s) - start )) s"
else
    echo "install_blender: WARNING: apt-get install blender failed after $(( $(date +%s) - start )) s; Blender tests will be skipped" >&2
fi
exit 0
