#!/usr/bin/env bash
# Crates whose no_std build (`--no-default-features`) the test command checks.
echo sip-dynamics sip-policy sip-control sip-link sip-hil sip-firmware
