#!/bin/sh
# tls.sh -- htatd over HTTPS (tls_cert_file, tls_key_file; libmicrohttpd
# with GnuTLS): certificates made here with openssl; a real client (curl
# --cacert) gets through, and refuses a certificate for another host or an
# expired one; plain HTTP to the TLS port gets nothing useful; relative
# file names are read in $CREDENTIALS_DIRECTORY (systemd's LoadCredential=);
# a non-loopback listener without TLS needs allow_plain_http = yes (and
# logs a warning); bad TLS settings are refused naming the key (exit 2),
# a key of another certificate among them; TLS 1.0 and 1.1 and suites
# without forward secrecy are refused (openssl s_client).
# Prints TAP lines.
. "$(dirname "$0")/lib.sh"

if [ ! -x "$HTATD" ]; then bail "$HTATD is built"; fi
if ! command -v openssl >/dev/null 2>&1; then
	echo "1..0 # SKIP openssl is not installed (scripts/deps.sh test installs it)"
	exit 0
fi

C=$T_DIR/certs
mkdir -p "$C"
# cert NAME DAYS SAN: a self-signed P-256 certificate NAME.crt with NAME.key
cert() {
	openssl req -new -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -keyout "$C/$1.key" \
		-subj "/CN=$1" -addext "subjectAltName=$3" -addext "basicConstraints=critical,CA:TRUE" \
		-out "$C/$1.csr" 2>/dev/null &&
		openssl x509 -req -in "$C/$1.csr" -signkey "$C/$1.key" -days "$2" -copy_extensions copy \
			-out "$C/$1.crt" 2>/dev/null
}
cert good 2 "DNS:localhost,IP:127.0.0.1" || bail "openssl makes a certificate"
cert wrong 2 "DNS:wrong.example"
cert expired -1 "DNS:localhost,IP:127.0.0.1"
check "openssl made the three certificates (good, wrong host, expired)" \
	test -s "$C/good.crt" -a -s "$C/wrong.crt" -a -s "$C/expired.crt"

# -- refused settings: exit 2 naming the key --------------------------------------------
refuse() {
	rm -f "$T_DIR/refuse.log"
	timeout 10 "$HTATD" --state-dir "$T_DIR/state-refuse" --workers 1 "$@" 2>"$T_DIR/refuse.log" </dev/null \
		>/dev/null
}
refuse --listen 127.0.0.1:0 --tls-cert "$C/good.crt"
eq "tls_cert_file without tls_key_file → exit 2" "$?" 2
check "… naming tls_key_file" grep -q 'tls_key_file: needed' "$T_DIR/refuse.log"
refuse --listen 127.0.0.1:0 --tls-cert "$C/none.crt" --tls-key "$C/good.key"
eq "a missing certificate file → exit 2" "$?" 2
check "… naming tls_cert_file" grep -q 'tls_cert_file: .*none.crt' "$T_DIR/refuse.log"
printf 'not a pem\n' >"$C/junk.crt"
refuse --listen 127.0.0.1:0 --tls-cert "$C/junk.crt" --tls-key "$C/good.key"
eq "a file that is not PEM → exit 2" "$?" 2
check "… naming tls_cert_file" grep -q 'tls_cert_file: .*not a PEM' "$T_DIR/refuse.log"
refuse --listen 127.0.0.1:0 --tls-cert "$C/good.crt" --tls-key "$C/wrong.key"
eq "a key that is not the certificate's → exit 2" "$?" 2
check "… saying so, naming tls_key_file (not 'cannot listen …: File exists')" \
	grep -q "tls_key_file: the private key does not match tls_cert_file's certificate" "$T_DIR/refuse.log"
printf 'allow_plain_http = maybe\n' >"$T_DIR/plain.conf"
refuse --listen 127.0.0.1:0 --config "$T_DIR/plain.conf"
eq "allow_plain_http = maybe → exit 2" "$?" 2
check "… naming allow_plain_http" grep -q 'allow_plain_http: invalid value' "$T_DIR/refuse.log"
TOKEN=$(head -c 24 /dev/urandom | od -An -tx1 | tr -d ' \n' | cut -c1-32)
printf '%s\n' "$TOKEN" >"$T_DIR/token"
refuse --listen 0.0.0.0:0 --token-file "$T_DIR/token"
eq "0.0.0.0 with a token but neither TLS nor allow_plain_http → exit 2" "$?" 2
check "… saying why (plain HTTP, tls_cert_file, allow_plain_http)" \
	grep -q 'refusing to listen on 0.0.0.0 over plain HTTP.*tls_cert_file.*allow_plain_http' "$T_DIR/refuse.log"
if HTAT_LISTEN=0.0.0.0:0 htatd_start --token-file "$T_DIR/token" --allow-plain-http; then
	ok "0.0.0.0 with allow_plain_http starts"
	check "… with a warning in the log" grep -q 'warn.*plain HTTP (allow_plain_http = yes)' "$T_DIR/htatd.log"
	htatd_stop
else
	not_ok "0.0.0.0 with allow_plain_http starts"
fi

# -- HTTPS ----------------------------------------------------------------------------
# start_tls NAME: htatd on 127.0.0.1 with certificate NAME; sets $PORT
start_tls() {
	_n=$1
	shift
	htatd_start --tls-cert "$C/$_n.crt" --tls-key "$C/$_n.key" --token-file "$T_DIR/token" "$@" || return 1
	PORT=$(cat "$T_DIR/port")
}
HTAT_TOKEN=$TOKEN
if start_tls good; then ok "htatd starts with tls_cert_file and tls_key_file"; else bail "htatd starts with TLS"; fi
check "… and says https:// in its log" grep -q "listening on https://127.0.0.1:$PORT/" "$T_DIR/htatd.log"
out=$(curl -sS --max-time 20 --cacert "$C/good.crt" "https://127.0.0.1:$PORT/healthz" 2>"$T_DIR/curl.err")
eq "curl --cacert: GET https://127.0.0.1/healthz works" "$(echo "$out" | jq -r .status 2>/dev/null)" ok
BASE=https://127.0.0.1:$PORT
req GET /api/v1/options --cacert "$C/good.crt"
eq "… and an API call with the token over HTTPS → 200" "$STATUS" 200
post_json /api/v1/simulations "$PRONE" --cacert "$C/good.crt"
eq "… a POST over HTTPS → 201" "$STATUS" 201
ID=$(jb .id)
_i=0
while [ "$(acurl --cacert "$C/good.crt" "$BASE/api/v1/simulations/$ID" | jq -r .state)" != done ] && [ "$_i" -lt 300 ]; do
	sleep 0.2
	_i=$((_i + 1))
done
eq "… and the run is done, polled over HTTPS" "$(acurl --cacert "$C/good.crt" "$BASE/api/v1/simulations/$ID" | jq -r .state)" done
curl -sS --max-time 20 "https://127.0.0.1:$PORT/healthz" >/dev/null 2>&1
eq "curl without the CA refuses the self-signed certificate (exit 60)" "$?" 60
out=$(curl -sS --max-time 10 "http://127.0.0.1:$PORT/healthz" 2>/dev/null)
rc=$?
check "plain HTTP to the TLS port gets no HTTP answer (curl exit $rc, nothing of /healthz)" \
	sh -c "[ $rc -ne 0 ] && ! printf '%s' '$out' | grep -q status"
kill -0 "$HTATD_PID" 2>/dev/null && ok "htatd still serves after the plain-HTTP attempt" || not_ok "htatd still serves"
htatd_stop

if start_tls wrong; then
	curl -sS --max-time 20 --cacert "$C/wrong.crt" "https://127.0.0.1:$PORT/healthz" >/dev/null 2>"$T_DIR/curl.err"
	eq "a certificate for wrong.example: curl to 127.0.0.1 refuses it (exit 60)" "$?" 60
	check "… because the name does not match" grep -qi 'subject\|name' "$T_DIR/curl.err"
	out=$(curl -sS --max-time 20 --cacert "$C/wrong.crt" --resolve "wrong.example:$PORT:127.0.0.1" \
		"https://wrong.example:$PORT/healthz" 2>/dev/null | jq -r .status 2>/dev/null)
	eq "… while as wrong.example the same certificate is accepted" "$out" ok
	htatd_stop
else
	not_ok "htatd starts with the wrong-host certificate"
fi
if start_tls expired; then
	curl -sS --max-time 20 --cacert "$C/expired.crt" "https://127.0.0.1:$PORT/healthz" >/dev/null 2>"$T_DIR/curl.err"
	eq "an expired certificate: curl refuses it (exit 60)" "$?" 60
	check "… saying it expired" grep -qi 'expired' "$T_DIR/curl.err"
	htatd_stop
else
	not_ok "htatd starts with the expired certificate"
fi

# -- versions and suites: TLS 1.2 and 1.3, forward secrecy only ------------------------------
# (an RSA certificate, so that a static-RSA key exchange could be offered at all)
openssl req -x509 -newkey rsa:2048 -nodes -keyout "$C/rsa.key" -subj /CN=localhost \
	-addext "subjectAltName=DNS:localhost,IP:127.0.0.1" -days 2 -out "$C/rsa.crt" 2>/dev/null
# hello ARGS...: the protocol and cipher openssl s_client agrees with htatd, "none" when refused
hello() {
	echo | timeout 10 openssl s_client -connect "127.0.0.1:$PORT" "$@" 2>/dev/null |
		sed -n 's/^New, \(TLSv[0-9.]*\), Cipher is \(.*\)/\1 \2/p' | grep . || echo none
}
if start_tls rsa; then
	eq "TLS 1.0 is refused" "$(hello -tls1 -cipher 'DEFAULT@SECLEVEL=0')" none
	eq "TLS 1.1 is refused" "$(hello -tls1_1 -cipher 'DEFAULT@SECLEVEL=0')" none
	eq "TLS 1.2 with a static RSA key exchange (no forward secrecy) is refused" \
		"$(hello -tls1_2 -cipher 'AES128-GCM-SHA256')" none
	eq "… and ECDHE with CBC and SHA-1" "$(hello -tls1_2 -cipher 'ECDHE-RSA-AES128-SHA')" none
	eq "TLS 1.2 with ECDHE and AES-GCM is served" "$(hello -tls1_2 -cipher 'ECDHE-RSA-AES128-GCM-SHA256')" \
		"TLSv1.2 ECDHE-RSA-AES128-GCM-SHA256"
	eq "TLS 1.3 is served" "$(hello -tls1_3 | cut -d' ' -f1)" TLSv1.3
	htatd_stop
else
	not_ok "htatd starts with an RSA certificate"
fi

# -- relative names: in $CREDENTIALS_DIRECTORY (systemd LoadCredential=) ----------------------
mkdir -p "$T_DIR/creds"
cp "$C/good.crt" "$T_DIR/creds/tls.crt"
cp "$C/good.key" "$T_DIR/creds/tls.key"
printf 'tls_cert_file = tls.crt\ntls_key_file = tls.key\n' >"$T_DIR/tls.conf"
if CREDENTIALS_DIRECTORY=$T_DIR/creds htatd_start --config "$T_DIR/tls.conf"; then
	PORT=$(cat "$T_DIR/port")
	out=$(curl -sS --max-time 20 --cacert "$C/good.crt" "https://127.0.0.1:$PORT/healthz" 2>/dev/null | jq -r .status)
	eq "tls_cert_file = tls.crt is read from \$CREDENTIALS_DIRECTORY: HTTPS works" "$out" ok
	htatd_stop
else
	not_ok "htatd starts with relative TLS names and CREDENTIALS_DIRECTORY"
fi
