"""Errors raised by rubi_client: one RubiError subclass per gRPC status code."""
from __future__ import annotations

from typing import Dict, Optional, Type

import grpc


class RubiError(Exception):
    """A call to rubid failed.

    Attributes:
        code: the gRPC status code (grpc.StatusCode), e.g. NOT_FOUND.
        message: rubid's own message, unchanged (it says what to fix).
        method: the RPC that failed, e.g. "rubi.v1.People/EnrollPerson", when known.
    """

    code: grpc.StatusCode = grpc.StatusCode.UNKNOWN

    def __init__(self, message: str, code: Optional[grpc.StatusCode] = None,
                 method: Optional[str] = None, note: Optional[str] = None) -> None:
        if code is not None:
            self.code = code
        self.message = message
        self.method = method
        self.note = note
        super().__init__(message)

    def __str__(self) -> str:
        where = self.method + ": " if self.method else ""
        text = "%s%s: %s" % (where, self.code.name, self.message)
        return text + (" (%s)" % self.note if self.note else "")


class CancelledError(RubiError):
    code = grpc.StatusCode.CANCELLED


class UnknownError(RubiError):
    code = grpc.StatusCode.UNKNOWN


class InvalidArgumentError(RubiError):
    code = grpc.StatusCode.INVALID_ARGUMENT


class DeadlineExceededError(RubiError):
    code = grpc.StatusCode.DEADLINE_EXCEEDED


class NotFoundError(RubiError):
    code = grpc.StatusCode.NOT_FOUND


class AlreadyExistsError(RubiError):
    code = grpc.StatusCode.ALREADY_EXISTS


class PermissionDeniedError(RubiError):
    code = grpc.StatusCode.PERMISSION_DENIED


class ResourceExhaustedError(RubiError):
    """rubid is at a limit (episodes, frame queue, pixels): retry later or send less."""

    code = grpc.StatusCode.RESOURCE_EXHAUSTED


class FailedPreconditionError(RubiError):
    code = grpc.StatusCode.FAILED_PRECONDITION


class AbortedError(RubiError):
    code = grpc.StatusCode.ABORTED


class OutOfRangeError(RubiError):
    code = grpc.StatusCode.OUT_OF_RANGE


class UnimplementedError(RubiError):
    code = grpc.StatusCode.UNIMPLEMENTED


class InternalError(RubiError):
    code = grpc.StatusCode.INTERNAL


class UnavailableError(RubiError):
    """rubid cannot be reached (or is shutting down)."""

    code = grpc.StatusCode.UNAVAILABLE


class DataLossError(RubiError):
    code = grpc.StatusCode.DATA_LOSS


class UnauthenticatedError(RubiError):
    """No or an unknown token (Client(token=...))."""

    code = grpc.StatusCode.UNAUTHENTICATED


_BY_CODE: Dict[grpc.StatusCode, Type[RubiError]] = {
    cls.code: cls for cls in (
        CancelledError, UnknownError, InvalidArgumentError, DeadlineExceededError,
        NotFoundError, AlreadyExistsError, PermissionDeniedError, ResourceExhaustedError,
        FailedPreconditionError, AbortedError, OutOfRangeError, UnimplementedError,
        InternalError, UnavailableError, DataLossError, UnauthenticatedError)
}

# google.rpc.Code numbers (FrameError.code, StreamError.code) -> grpc.StatusCode.
_BY_NUMBER: Dict[int, grpc.StatusCode] = {c.value[0]: c for c in grpc.StatusCode}


def error_class(code: grpc.StatusCode) -> Type[RubiError]:
    """The RubiError subclass for a status code (RubiError itself for OK or unmapped)."""
    return _BY_CODE.get(code, RubiError)


def make_error(code: grpc.StatusCode, message: str, method: Optional[str] = None,
               note: Optional[str] = None) -> RubiError:
    """A RubiError of the class matching `code`."""
    return error_class(code)(message, code=code, method=method, note=note)


def from_code_number(number: int, message: str, method: Optional[str] = None) -> RubiError:
    """A RubiError from a google.rpc.Code number (as in FrameError and StreamError)."""
    return make_error(_BY_NUMBER.get(number, grpc.StatusCode.UNKNOWN), message, method)


def from_rpc_error(error: grpc.RpcError, method: Optional[str] = None) -> RubiError:
    """Converts a grpc.RpcError (a failed call) into the matching RubiError."""
    code = error.code() if hasattr(error, "code") else grpc.StatusCode.UNKNOWN
    details = error.details() if hasattr(error, "details") else str(error)
    return make_error(code or grpc.StatusCode.UNKNOWN, details or "", method)
