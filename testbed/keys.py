"""Pre-shared key files of the testbed protocol (docs/testbed-protocol.md, "Keys").

A key file holds 32 random bytes as 64 hexadecimal digits and a newline, nothing else, and its
owner only may read it: both ends refuse a file that its group or others can read, one that
belongs to another user than the reading process's (root's may be read by any), a missing one, or
one that holds anything else, with the reason. Without a key file a link is allowed on loopback only (protocol.NO_KEY).
"""
import ipaddress
import os
import secrets
import socket
import stat

from .protocol import KEY_SIZE, NO_KEY

#: the environment variable that names the bridge's key file when its parameter key_file is empty
KEY_FILE_VARIABLE = "GANTRY_CRANE_TESTBED_KEY"


class KeyFileError(ValueError):
    """A key file that cannot be used; the text says why and what to do."""


def generate(path):
    """Write a new key file at ``path`` (mode 0600); an existing file is never overwritten."""
    try:
        descriptor = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        raise KeyFileError(f"key file {path} exists already; it is not overwritten (remove it first to replace "
                           "the key at both ends)") from None
    except OSError as error:
        raise KeyFileError(f"cannot write key file {path}: {error.strerror or error}") from None
    with os.fdopen(descriptor, "w") as file:
        file.write(secrets.token_bytes(KEY_SIZE).hex() + "\n")


#: [bytes] read of a key file at most: a key file has 65; one larger is refused by its size
MAX_KEY_FILE = 65536


def _user(uid):
    """``uid`` and its name, for messages."""
    try:
        import pwd
        return f"{uid} ({pwd.getpwuid(uid).pw_name})"
    except (ImportError, KeyError):
        return str(uid)


def parse(data):
    """The key in a key file's bytes: exactly 64 hexadecimal digits, and a newline or nothing after
    them; None for anything else."""
    digits = data[:-1] if data.endswith(b"\n") else data
    if len(digits) != 2 * KEY_SIZE or not all(c in b"0123456789abcdefABCDEF" for c in digits):
        return None
    return bytes.fromhex(digits.decode("ascii"))


def load(path):
    """The key [32 bytes] in the key file at ``path``; KeyFileError if it is missing, not a regular
    file, readable by its group or others, owned by another user than this process's (or root),
    or anything but 64 hexadecimal digits and a final newline."""
    try:
        # no link followed, and no wait on a FIFO: what is opened is checked before it is read
        descriptor = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise KeyFileError(f"key file {path} does not exist; make one with `crane-testbed keygen {path}` and copy "
                           "it to both ends") from None
    except OSError as error:
        raise KeyFileError(f"cannot read key file {path}: {error.strerror or error}") from None
    try:
        status = os.fstat(descriptor)
        if not stat.S_ISREG(status.st_mode):
            raise KeyFileError(f"key file {path} is not a regular file")
        if status.st_mode & 0o077:
            raise KeyFileError(f"key file {path} can be read or written by others than its owner (mode "
                               f"{stat.S_IMODE(status.st_mode):04o}): a key others can read authenticates nothing; "
                               f"`chmod 600 {path}`")
        user = os.geteuid() if hasattr(os, "geteuid") else None
        if user is not None and status.st_uid not in (user, 0):
            raise KeyFileError(f"key file {path} belongs to user {_user(status.st_uid)}, not to this process's user "
                               f"{_user(user)}{'' if user == 0 else ' or root'}: each end must own its copy of the "
                               f"key; `chown {user} {path}`")
        data = b""
        while len(data) <= MAX_KEY_FILE and (chunk := os.read(descriptor, MAX_KEY_FILE + 1 - len(data))):
            data += chunk
    except OSError as error:
        raise KeyFileError(f"cannot read key file {path}: {error.strerror or error}") from None
    finally:
        os.close(descriptor)
    key = parse(data)
    if key is None:
        size = f"more than {MAX_KEY_FILE} bytes" if len(data) > MAX_KEY_FILE else f"{len(data)} bytes"
        raise KeyFileError(f"key file {path} does not hold {2 * KEY_SIZE} hexadecimal digits and a newline, nothing "
                           f"else (it holds {size}); make one with `crane-testbed keygen FILE`")
    if key == NO_KEY:
        raise KeyFileError(f"key file {path} holds the all-zero key, which is the public key of a link without one")
    return key


def is_loopback(address):
    """Whether ``address`` (numeric, or a name resolved here, every address it has) is a loopback
    address (127.0.0.0/8, ::1)."""
    try:
        return ipaddress.ip_address(address).is_loopback
    except ValueError:
        try:
            found = {info[4][0] for info in socket.getaddrinfo(address, None, socket.AF_UNSPEC, socket.SOCK_DGRAM)}
        except (OSError, UnicodeError):
            return False
        return bool(found) and all(ipaddress.ip_address(host.split("%")[0]).is_loopback for host in found)


def require_key_off_loopback(key, address, what):
    """Refuse (KeyFileError) to ``what`` a non-loopback ``address`` without a key."""
    if key is None and not is_loopback(address):
        raise KeyFileError(f"{what} {address} without a key: it is not a loopback address, and anyone on the "
                           "network could command the crane. Make a key file with `crane-testbed keygen FILE`, copy "
                           "it to both ends and name it (docs/testbed-protocol.md, \"Keys\")")
