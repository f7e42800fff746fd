#!/usr/bin/env bash
# Certificates for a fleet (docs/fleet.md): a CA of the farm's own, the router's
# certificate for its host name, and one per tractor and office, each named by its
# common name (the router's access rules know them by it). ECDSA P-256, for rustls.
#
#   bash config/fleet/make-certs.sh DIR ROUTER_HOST NAME...
#   bash config/fleet/make-certs.sh /etc/rollwatch/fleet office.example north south office
#
# DIR/ca.pem goes to every party (tls_root_ca); DIR/NAME.pem and DIR/NAME.key to NAME
# only. DIR/ca.key signs new tractors: keep it off the network.
set -euo pipefail
[ $# -ge 3 ] || { echo "usage: $0 DIR ROUTER_HOST NAME..." >&2; exit 2; }
dir=$1; host=$2; shift 2
mkdir -p "$dir"
cd "$dir"
days=${ROLLWATCH_CERT_DAYS:-825}
if [ ! -f ca.key ]; then
  openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes \
    -keyout ca.key -out ca.pem -days "$days" -subj "/CN=rollwatch fleet CA" \
    -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign" 2>/dev/null
  chmod 600 ca.key
fi
sign() { # NAME SAN
  openssl req -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes \
    -keyout "$1.key" -out "$1.csr" -subj "/CN=$1" 2>/dev/null
  printf 'basicConstraints=CA:FALSE\nkeyUsage=digitalSignature\nextendedKeyUsage=serverAuth,clientAuth\nsubjectAltName=%s\n' "$2" > "$1.ext"
  openssl x509 -req -in "$1.csr" -CA ca.pem -CAkey ca.key -CAcreateserial \
    -out "$1.pem" -days "$days" -extfile "$1.ext" 2>/dev/null
  rm -f "$1.csr" "$1.ext"
  chmod 600 "$1.key"
}
san="DNS:$host"
case $host in *[!0-9.]*) ;; *) san="IP:$host" ;; esac
[ "$host" = localhost ] && san="DNS:localhost,IP:127.0.0.1"
sign "$host" "$san"
for n in "$@"; do
  sign "$n" "DNS:$n"
done
echo "made in $dir: ca.pem, $host.{pem,key} (the router), $(printf '%s.{pem,key} ' "$@")"
