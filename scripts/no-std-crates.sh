#!/usr/bin/env bash
# Crates whose no_std build (`--no-default-features`) CI checks.
echo sip-dynamics
sip-policy
sip-control
