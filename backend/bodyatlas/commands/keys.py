"""`bodyatlas keys create|list|revoke`: API keys of the service (stored hashed; the token is shown once)."""

from __future__ import annotations

import contextlib

from bodyatlas.commands.common import CommandError, emit


def register(sub) -> None:
    p = sub.add_parser("keys", help="create, list and revoke API keys of the service")
    ks = p.add_subparsers(dest="keys_command", metavar="ACTION")
    c = ks.add_parser("create", help="create a key and print its token (shown once)")
    c.add_argument("--name", required=True, help="who or what the key is for")
    c.add_argument("--admin", action="store_true", help="the key sees and deletes every key's datasets and charts")
    c.add_argument("--json", action="store_true")
    ls = ks.add_parser("list", help="list keys (ids, names, dates; never tokens)")
    ls.add_argument("--json", action="store_true")
    r = ks.add_parser("revoke", help="revoke a key by id")
    r.add_argument("key_id")
    r.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def _session():
    from bodyatlas.settings import get_settings
    from bodyatlas.store.db import session_factory, upgrade

    url = get_settings().resolved_database_url
    upgrade(url)
    return session_factory(url)()


def _row(k) -> dict:
    return {"id": k.id, "name": k.name, "admin": bool(k.admin), "created_at": k.created_at.isoformat(),
            "revoked_at": k.revoked_at.isoformat() if k.revoked_at else None}


def run(args) -> int:
    from bodyatlas.api.auth import create_key, revoke_key
    from bodyatlas.store.repositories import ApiKeyRepository

    if not getattr(args, "keys_command", None):
        raise CommandError("say what to do: bodyatlas keys create|list|revoke", code=2)
    with contextlib.closing(_session()) as s:
        if args.keys_command == "create":
            if not args.name.strip():
                raise CommandError("--name must not be empty", code=2)
            key, token = create_key(s, args.name.strip(), admin=args.admin)
            emit({**_row(key), "token": token}, args.json,
                 human=f"{token}\n({'admin ' if key.admin else ''}key {key.id} for {key.name!r}: store the token now, "
                       "it is not shown again; "
                       "send it as the X-API-Key header)")
        elif args.keys_command == "list":
            rows = [_row(k) for k in ApiKeyRepository(s).all()]
            emit({"keys": rows}, args.json,
                 human="\n".join(f"{r['id']}  {r['name']}{'  (admin)' if r['admin'] else ''}  created {r['created_at']}"
                                 + (f"  REVOKED {r['revoked_at']}" if r["revoked_at"] else "") for r in rows)
                 or "no API keys")
        else:
            try:
                key = revoke_key(s, args.key_id)
            except ValueError as exc:
                raise CommandError(str(exc)) from None
            emit(_row(key), args.json, human=f"revoked key {key.id} ({key.name})")
    return 0
