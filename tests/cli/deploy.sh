#!/bin/sh
# CLI tests of putting the site on the internet: oyk-serve --tls-cert and
# --tls-key (HTTPS and WSS on its one port, plain HTTP refused, every bad
# certificate or key named), then examples/deploy/nginx-oyk.conf itself
# run by Debian's nginx in front of a plain oyk-serve: pages, REST, a
# download, the redirect, both streams, a replay and an /embed/v1 session
# over wss. OYK_BIN points at the binaries; OYK_TEST_DEPLOY_PORT (default
# 8769) is oyk-serve's port, OYK_NGINX_PORTS (default "8443 8080") nginx's
# TLS and plain ones. Skipped (with a message) without openssl; the nginx
# half without nginx (make deps installs both).
set -u
: "${OYK_BIN:?set OYK_BIN to the folder of the oyk-* binaries}"
PATH="$OYK_BIN:$PATH:/usr/sbin:/sbin"
export PATH
root=$(cd "$(dirname "$0")/../.." && pwd)
port=${OYK_TEST_DEPLOY_PORT:-8769}
set -- ${OYK_NGINX_PORTS:-8443 8080}
ntls=$1 nhttp=$2
web=$root/build/web
[ -d "$web" ] || web=$OYK_BIN/../web
tmp=$(mktemp -d)
pids=""
cleanup() {
	for p in $pids; do kill "$p" 2>/dev/null; done
	for p in $pids; do wait "$p" 2>/dev/null; done
	rm -rf "$tmp"
}
trap cleanup EXIT
trap 'exit 1' INT TERM

. "$(dirname "$0")/lib.sh"
done_() {
	echo "deploy: $pass passed, $fail failed"
	[ "$fail" = 0 ] || { for f in "$tmp"/*.log; do echo "--- $f"; tail -c 2000 "$f"; done >&2; exit 1; }
	exit 0
}

if ! command -v openssl >/dev/null 2>&1; then
	echo "deploy: SKIP: openssl is not installed (make deps installs it)"
	exit 0
fi
for p in "$port" "$ntls" "$nhttp"; do
	if ss -Hltn "sport = :$p" | grep -q .; then
		echo "deploy: port $p is in use (OYK_TEST_DEPLOY_PORT, OYK_NGINX_PORTS)" >&2
		exit 1
	fi
done

# a throwaway certificate for 127.0.0.1, and a key that is not its
openssl req -x509 -newkey rsa:2048 -nodes -days 2 -subj /CN=127.0.0.1 \
	-addext subjectAltName=IP:127.0.0.1 -keyout "$tmp/key.pem" \
	-out "$tmp/cert.pem" 2>"$tmp/openssl.log" || { bad "openssl req"; done_; }
openssl req -x509 -newkey rsa:2048 -nodes -days 2 -subj /CN=other \
	-keyout "$tmp/other.pem" -out "$tmp/other-cert.pem" 2>>"$tmp/openssl.log"
openssl pkey -in "$tmp/key.pem" -aes256 -passout pass:secret -out "$tmp/enc.pem"

db=$tmp/d.db
oyk-evolve --db "$db" --seed 5 --generations 2 --duration 2 --quiet >/dev/null 2>&1
eq "fixture" $? 0
echo paused >"$db.paused" # the record holds still
genomes=$(sqlite3 "$db" 'SELECT count(*) FROM genomes')
gid=$(sqlite3 "$db" 'SELECT id FROM genomes ORDER BY fitness DESC LIMIT 1')

# ---- usage and refusals: nothing listens, nothing on stdout ----
oyk-serve --help >"$tmp/out" 2>&1
has "--help --tls-cert" "[--tls-cert FILE --tls-key FILE]" "$tmp/out"
has "--help --tls-key" "--tls-key FILE        its PEM private key" "$tmp/out"
S="oyk-serve --db $db --port $port --web $web"
refused() { # NAME STATUS MESSAGE ARGS...
	name=$1 want=$2 msg=$3
	shift 3
	$S "$@" </dev/null >"$tmp/out" 2>"$tmp/err"
	eq "$name: exit" $? "$want"
	eq "$name: stdout" "$(wc -c <"$tmp/out" | tr -d ' ')" 0
	has "$name: message" "$msg" "$tmp/err"
}
refused "cert without key" 2 "oyk-serve: --tls-cert without --tls-key" --tls-cert "$tmp/cert.pem"
refused "key without cert" 2 "oyk-serve: --tls-key without --tls-cert" --tls-key "$tmp/key.pem"
refused "missing cert" 1 "oyk-serve: cannot read the certificate '$tmp/none.pem': No such file or directory" \
	--tls-cert "$tmp/none.pem" --tls-key "$tmp/key.pem"
refused "missing key" 1 "oyk-serve: cannot read the private key '$tmp/none.pem': No such file or directory" \
	--tls-cert "$tmp/cert.pem" --tls-key "$tmp/none.pem"
refused "a key for a cert" 1 "oyk-serve: '$tmp/key.pem' holds no PEM certificate" \
	--tls-cert "$tmp/key.pem" --tls-key "$tmp/key.pem"
refused "a cert for a key" 1 "oyk-serve: '$tmp/cert.pem' holds no unencrypted PEM private key" \
	--tls-cert "$tmp/cert.pem" --tls-key "$tmp/cert.pem"
refused "an encrypted key" 1 "oyk-serve: '$tmp/enc.pem' holds no unencrypted PEM private key" \
	--tls-cert "$tmp/cert.pem" --tls-key "$tmp/enc.pem"
refused "another's key" 1 "oyk-serve: the private key '$tmp/other.pem' does not match the certificate '$tmp/cert.pem'" \
	--tls-cert "$tmp/cert.pem" --tls-key "$tmp/other.pem"

# The WebSocket client: "frames URL N" prints how many of the first N
# messages are frames, the first frame's members and whether deflate was
# agreed; "replay URL" the start's and the end's figures; "embed URL KEY"
# one embodiment, message types in order. wss:// trusts only cert.pem.
cat >"$tmp/ws.py" <<'EOF'
import asyncio, json, ssl, sys
import websockets

mode, url = sys.argv[1], sys.argv[2]
ctx = ssl.create_default_context(cafile=sys.argv[-1]) if url.startswith("wss:") else None


async def recv(ws):
    m = await asyncio.wait_for(ws.recv(), 20)
    return json.loads(m)


async def frames(n):
    async with websockets.connect(url, ssl=ctx, max_size=2 ** 22) as ws:
        got = [await recv(ws) for _ in range(n)]
        fr = [m for m in got if "type" not in m]
        print(len(fr), ",".join(fr[0]) if fr else "-",
              "deflate" if ws.extensions else "plain")


async def replay():
    async with websockets.connect(url, ssl=ctx, max_size=2 ** 22) as ws:
        start, last, n = await recv(ws), None, 0
        async for text in ws:
            m = json.loads(text)
            if "type" in m:
                last = m
                break
            n += 1
        print(start["type"], start["genome_id"], n > 60, last and last["type"])


async def embed(key):
    seen = []
    async with websockets.connect(url, ssl=ctx, subprotocols=[
            "oykos.embed.v1", "oykos.embed.v1+key." + key]) as ws:
        seen.append(ws.subprotocol)
        seen.append((await recv(ws))["type"])
        await ws.send(json.dumps({"type": "embody_request", "body": {"source": "random"}}))
        while True:
            m = await recv(ws)
            if m["type"] != "step_observation":
                break
        seen.append(m["type"])
        nj, answered = m.get("n_joints", 0), 0
        while answered < 5:
            m = await recv(ws)
            if m["type"] == "step_observation":
                await ws.send(json.dumps({"type": "step_action", "step": m["step"],
                                          "action": [0.0] * nj}))
                answered += 1
            elif m["type"] != "step_skipped":
                seen.append("unexpected " + m["type"])
                break
        seen.append("%d step_observation" % answered)
        await ws.send(json.dumps({"type": "release"}))
        while m["type"] != "terminated":
            m = await recv(ws)
        seen.append("terminated " + m["reason"])
    print(" ".join(seen))


try:
    asyncio.run({"frames": lambda: frames(int(sys.argv[3])), "replay": replay,
                 "embed": lambda: embed(sys.argv[3])}[mode]())
except Exception as e:  # the caller compares what is printed
    print("error", type(e).__name__, e)
EOF
ws() { /usr/bin/python3 "$tmp/ws.py" "$@" "$tmp/cert.pem" 2>&1; }
C="curl -sS --max-time 10 --cacert $tmp/cert.pem"
up() { # URL PID: the server answers and its World is running
	i=0
	while [ $i -lt 150 ]; do
		[ "$($C "$1/api/biosphere" 2>/dev/null | jq -r .active 2>/dev/null)" = true ] && return 0
		kill -0 "$2" 2>/dev/null || return 1
		sleep 0.2
		i=$((i + 1))
	done
	return 1
}
serve() { # LOG ARGS...: oyk-serve in the background, its pid in $srv
	log=$1
	shift
	$S --residents 3 --jobs 1 "$@" >"$tmp/$log" 2>&1 &
	srv=$!
	pids="$pids $srv"
}
stop() { # PID: SIGTERM, and its exit status
	kill -TERM "$1"
	wait "$1"
}

# ---- oyk-serve --tls-cert: HTTPS and WSS on one port ----
serve tls.log --tls-cert "$tmp/cert.pem" --tls-key "$tmp/key.pem"
https=https://127.0.0.1:$port
up "$https" "$srv" || { bad "the TLS server did not come up"; done_; }
has "says https" "oyk-serve: serving https://127.0.0.1:$port/" "$tmp/tls.log"
# --host 127.0.0.1 (the default) is that address alone, not every one
eq "listens on 127.0.0.1 only" "$(ss -Hltn "sport = :$port" | awk '{print $4}')" "127.0.0.1:$port"
eq "page over https" "$($C -o "$tmp/page" -w '%{http_code} %{content_type}' "$https/")" "200 text/html; charset=utf-8"
has "the landing page" "<html" "$tmp/page"
eq "lab page over https" "$($C -o /dev/null -w '%{http_code}' "$https/lab")" 200
eq "/api/stats over https" "$($C "$https/api/stats" | jq -c '[.morphologies_catalogued, .biosphere_active]')" "[$genomes,true]"
eq "HTTP/1.1, no h2" "$($C --http2 -o /dev/null -w '%{http_version}' "$https/api/stats")" 1.1
eq "/biosphere/stream over wss" "$(ws frames "wss://127.0.0.1:$port/biosphere/stream" 5)" "5 t,uptime,residents deflate"
eq "/stream over wss" "$(ws frames "wss://127.0.0.1:$port/stream" 3 | cut -d' ' -f2)" "t,generation,creature_id,fitness_so_far,bodies"
# the whole port is TLS: a plain request fails the handshake, unanswered
plain=$(curl -s --max-time 5 -w ' %{http_code}' "http://127.0.0.1:$port/")
rc=$?
eq "plain http: no answer" "$plain" " 000"
[ "$rc" != 0 ] && ok || bad "plain http: curl exit 0"
eq "plain ws: refused" "$(ws frames "ws://127.0.0.1:$port/biosphere/stream" 1 | cut -d' ' -f1)" error
eq "untrusted certificate refused" "$(curl -s --max-time 5 -o /dev/null -w '%{http_code}' "$https/")" 000
eq "still serving" "$($C -o /dev/null -w '%{http_code}' "$https/api/stats")" 200
stop "$srv"
eq "TLS server stops cleanly" $? 0

# ---- nginx in front of a plain oyk-serve, with the shipped site file ----
if ! command -v nginx >/dev/null 2>&1; then
	echo "deploy: SKIP nginx: not installed (make deps installs it)"
	done_
fi
site=$root/examples/deploy/nginx-oyk.conf
ngx=$tmp/nginx
mkdir -p "$ngx"
# what is moved must be there exactly once, or the test would run
# something else than the file
for l in 'listen 80;' 'listen \[::\]:80;' 'listen 443 ssl http2;' \
	'listen \[::\]:443 ssl http2;' 'server 127.0.0.1:8765;' \
	'ssl_certificate .*/fullchain.pem;' 'ssl_certificate_key .*/privkey.pem;'; do
	eq "site file has '$l'" "$(grep -c "^ *$l\$" "$site")" 1
done
sed -e "s|listen 80;|listen 127.0.0.1:$nhttp;|" \
	-e "s|listen 443 ssl http2;|listen 127.0.0.1:$ntls ssl http2;|" \
	-e '/listen \[::\]:/d' \
	-e "s|server 127.0.0.1:8765;|server 127.0.0.1:$port;|" \
	-e "s|\(ssl_certificate  *\).*/fullchain.pem;|\1$tmp/cert.pem;|" \
	-e "s|\(ssl_certificate_key  *\).*/privkey.pem;|\1$tmp/key.pem;|" \
	"$site" >"$ngx/oyk.conf"
eq "adapted lines" "$(diff "$site" "$ngx/oyk.conf" | grep -c '^<')" 7
{
	# workers run as the master's user (as root, nginx would pick nobody,
	# who cannot enter $tmp)
	[ "$(id -u)" = 0 ] && echo "user root;"
	cat <<EOF
daemon off;
pid $ngx/nginx.pid;
error_log $ngx/error.log info;
worker_processes 1;
events { worker_connections 256; }
http {
    access_log $ngx/access.log;
    client_body_temp_path $ngx/body;
    proxy_temp_path $ngx/proxy;
    fastcgi_temp_path $ngx/fastcgi;
    uwsgi_temp_path $ngx/uwsgi;
    scgi_temp_path $ngx/scgi;
    include $ngx/oyk.conf;
}
EOF
} >"$ngx/nginx.conf"
nginx -t -p "$ngx" -c "$ngx/nginx.conf" -e "$ngx/error.log" >"$tmp/nginx-t.log" 2>&1
eq "nginx -t" $? 0
nginx -p "$ngx" -c "$ngx/nginx.conf" -e "$ngx/error.log" >"$tmp/nginx.log" 2>&1 &
nginx_pid=$!
pids="$pids $nginx_pid"
key=$(oyk-serve key add --workspace w --tier free --db "$db" 2>/dev/null)
echo "deploy-test-admin-token" >"$tmp/token"
chmod 600 "$tmp/token"
serve plain.log --admin-token-file "$tmp/token"
up "http://127.0.0.1:$port" "$srv" || { bad "the plain server did not come up"; done_; }
px=https://127.0.0.1:$ntls
up "$px" "$nginx_pid" || { bad "nginx did not come up"; done_; }
$C -D "$tmp/h" -o "$tmp/page" "$px/" >/dev/null
has "page through nginx" "<html" "$tmp/page"
has "HSTS from nginx" "strict-transport-security: max-age=31536000" "$tmp/h"
has "the server's CSP passed on" "content-security-policy: default-src 'none'" "$tmp/h"
eq "/api/stats through nginx" "$($C "$px/api/stats" | jq -c '[.morphologies_catalogued, .biosphere_active]')" "[$genomes,true]"
eq "/api/genome/ID through nginx" "$($C "$px/api/genome/$gid")" "$(sqlite3 "$db" "SELECT genome_json FROM genomes WHERE id = '$gid'")"
eq "unknown genome through nginx" "$($C -o /dev/null -w '%{http_code}' "$px/api/genome/$(echo "$gid" | tr 0-9a-f f-f)")" 404
$C -D "$tmp/h" -o "$tmp/genomes.jsonl" "$px/api/dataset/exports?table=genomes&format=jsonl"
eq "a download through nginx" "$(wc -l <"$tmp/genomes.jsonl" | tr -d ' ')" "$genomes"
has "as an attachment" 'content-disposition: attachment; filename="oyk-genomes.jsonl"' "$tmp/h"
eq "plain http redirects" "$(curl -s --max-time 5 -o /dev/null -w '%{http_code} %{redirect_url}' "http://127.0.0.1:$nhttp/lab?x=1")" \
	"301 https://127.0.0.1/lab?x=1"
pw=wss://127.0.0.1:$ntls
eq "/biosphere/stream through nginx" "$(ws frames "$pw/biosphere/stream" 5)" "5 t,uptime,residents deflate"
eq "/stream through nginx" "$(ws frames "$pw/stream" 3 | cut -d' ' -f2,3)" "t,generation,creature_id,fitness_so_far,bodies deflate"
eq "/replay through nginx" "$(ws replay "$pw/replay?genome=$gid" | cut -d' ' -f1-4)" "replay_start $gid True eval_complete"
eq "/embed/v1 through nginx" "$(ws embed "$pw/embed/v1" "$key")" \
	"oykos.embed.v1 session_open embody_grant 5 step_observation terminated released"
eq "the session in the record" "$(sqlite3 "$db" 'SELECT body_source, end_reason, steps >= 5 FROM embed_sessions')" "random|released|1"
eq "nginx saw every upgrade" "$(grep -c '" 101 ' "$ngx/access.log")" 4
# the server knows nginx's clients apart (X-Forwarded-For from loopback,
# its default trusted proxy): five wrong tokens from one client lock that
# client out, not the other, although both reach it from 127.0.0.1
guess() { # SOURCE: a wrong admin token from that address, through nginx
	$C --interface "$1" -o /dev/null 2>>"$tmp/guess.err" -w '%{http_code}' -X POST \
		-H "Authorization: Bearer wrong-$1" "$px/api/run/pause"
}
codes=""
for i in 1 2 3 4 5 6; do codes="$codes $(guess 127.0.0.2)"; done
eq "client 127.0.0.2: five wrong tokens, then 429" "$codes" " 401 401 401 401 401 429"
eq "client 127.0.0.3 is another client" "$(guess 127.0.0.3)" 401
stop "$srv"
eq "plain server stops cleanly" $? 0
kill -TERM "$nginx_pid"
wait "$nginx_pid"
eq "nginx stops" $? 0
pids=""
eq "no nginx alarms" "$(grep -E '\[(emerg|alert|crit)\]' "$ngx/error.log")" ""
cat "$tmp/guess.err" >&2 2>/dev/null
done_
