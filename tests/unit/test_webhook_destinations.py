"""Webhook destinations (server-side request forgery): only public addresses unless the operator opens a
network; refused at registration for literal addresses and loopback names, and at delivery after resolving
(a name that resolves inside, or an address spelled as a number); redirects are not followed."""

from __future__ import annotations

import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

from bodyatlas.errors import InputError
from bodyatlas.webhooks import address_allowed, check_url, networks
from bodyatlas.worker.webhooks import post

from .api_client import client as _client
from .api_client import new_key as _key

API = "/api/v1"


@pytest.mark.parametrize("address, allowed", [
    ("93.184.215.14", True), ("2606:2800:21f:cb07:6820:80da:af6b:8b2c", True),
    ("127.0.0.1", False), ("127.8.9.10", False), ("::1", False), ("10.1.2.3", False), ("172.16.0.1", False),
    ("192.168.1.1", False), ("169.254.169.254", False), ("100.64.0.1", False), ("0.0.0.0", False),
    ("224.0.0.1", False), ("fe80::1", False), ("fd00::1", False), ("::ffff:127.0.0.1", False),
    ("::ffff:10.0.0.1", False), ("not an address", False)])
def test_only_global_unicast_addresses_are_allowed_by_default(address, allowed):
    assert address_allowed(address) is allowed


def test_an_opened_network_allows_its_addresses_only():
    opened = networks(["10.20.0.0/16", "fd00::/8", "127.0.0.1"])
    assert address_allowed("10.20.3.4", opened) and address_allowed("fd00::5", opened)
    assert address_allowed("127.0.0.1", opened) and address_allowed("::ffff:127.0.0.1", opened)
    assert not address_allowed("10.21.0.1", opened) and not address_allowed("127.0.0.2", opened)


@pytest.mark.parametrize("url", ["http://127.0.0.1:8000/h", "http://[::1]/h", "http://10.0.0.5/h",
                                 "http://169.254.169.254/latest/meta-data/", "http://localhost:8000/h",
                                 "http://LOCALHOST./h", "http://api.localhost/h", "http://[::ffff:127.0.0.1]/h"])
def test_registration_refuses_inside_literal_addresses_and_loopback_names(url):
    with pytest.raises(InputError, match="not a public address"):
        check_url(url)
    check_url(url, networks(["127.0.0.0/8", "::1", "10.0.0.0/8", "169.254.0.0/16", "::ffff:0:0/96"]))


def test_registration_through_the_api_answers_422_for_an_inside_address(app_with):
    a = _client(app_with(write_requires_key="true"), _key("a"))
    r = a.post(f"{API}/webhooks", json={"url": "http://169.254.169.254/latest/meta-data/"})
    assert r.status_code == 422 and r.json()["code"] == "invalid_input" and "public" in r.json()["detail"]
    a = _client(app_with(write_requires_key="true", webhook_allowed_networks='["169.254.0.0/16"]'), _key("b"))
    assert a.post(f"{API}/webhooks", json={"url": "http://169.254.169.254/h"}).status_code == 201


def test_a_bad_allowed_network_is_a_settings_error():
    from pydantic import ValidationError

    from bodyatlas.settings import Settings

    with pytest.raises(ValidationError, match="WEBHOOK_ALLOWED_NETWORKS"):
        Settings(webhook_allowed_networks=["10.0.0.0/33"])


@pytest.fixture()
def receiver():
    hits = []

    class Handler(BaseHTTPRequestHandler):
        def do_POST(self):  # noqa: N802 - the http.server name
            self.rfile.read(int(self.headers.get("Content-Length") or 0))
            hits.append(self.path)
            if self.path == "/redirect":
                self.send_response(307)
                self.send_header("Location", f"http://127.0.0.1:{self.server.server_port}/target")
            else:
                self.send_response(204)
            self.end_headers()

        def log_message(self, *_a):
            pass

    server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    yield server.server_port, hits
    server.shutdown()


def test_delivery_connects_only_where_allowed(receiver):
    port, hits = receiver
    # by name and by a numeric spelling of 127.0.0.1 (which registration cannot see): refused, nothing sent
    for host in ("localhost", "2130706433", "0x7f000001"):
        status, error, refused = post(f"http://{host}:{port}/in", b"{}", {}, 5.0)
        assert (status, refused) == (None, True) and "not a public address" in error, (host, error)
    assert hits == []
    status, error, refused = post(f"http://127.0.0.1:{port}/in", b"{}", {}, 5.0, networks(["127.0.0.0/8"]))
    assert (status, error, refused) == (204, None, False) and hits == ["/in"]


def test_delivery_does_not_follow_redirects(receiver):
    port, hits = receiver
    status, error, refused = post(f"http://127.0.0.1:{port}/redirect", b"{}", {}, 5.0, networks(["127.0.0.1"]))
    assert status == 307 and "not followed" in error and not refused and hits == ["/redirect"]
