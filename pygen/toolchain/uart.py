"""The bit rate a target's UART makes for ``[mavlink] baud``: the divisor its driver computes.

The same search as the firmware does at boot, in integers: ``nxp-16550`` (LPC2148, LPC1768;
``lpc_uart_divisor`` in ``firmware/common/lpc_uart.h``): divisor latch DL and fractional
divider MULVAL / DIVADDVAL, ``baud = PCLK / (16 * DL * (1 + DIVADDVAL / MULVAL))``, DL >= 3
when DIVADDVAL > 0, the nearest rate; ``stm32-usart`` (STM32F407 USART1, oversampling by 16):
``BRR = round(PCLK / baud)``, ``baud = PCLK / BRR``. :func:`check_uart_baud` refuses a rate
more than :data:`MAX_BAUD_ERROR` off at the target's planned peripheral clock: the far end
samples each bit in its middle, and 8N1 framing tolerates a few per cent in all.
"""
from __future__ import annotations

from pygen.core.errors import BuildError
from pygen.toolchain.targets import BoardSpec

__all__ = ["MAX_BAUD_ERROR", "uart_baud", "check_uart_baud"]

#: Largest relative bit-rate error accepted (the far end's own error comes on top).
MAX_BAUD_ERROR = 0.02


def _nxp_16550(pclk: int, baud: int) -> int:
    best_rate, best_err = pclk // 16, None  # DL 1, FDR 0x10: what the driver falls back to
    for mul in range(1, 16):
        for add in range(mul):
            den = 16 * baud * (mul + add)
            dl = (pclk * mul + den // 2) // den
            if dl == 0 or dl > 0xFFFF or (add != 0 and dl < 3):
                continue
            rate = pclk * mul // (16 * dl * (mul + add))
            err = abs(rate - baud)
            if best_err is None or err < best_err:
                best_rate, best_err = rate, err
    return best_rate


def _stm32_usart(pclk: int, baud: int) -> int:
    brr = (pclk + baud // 2) // baud
    return pclk // max(brr, 1)


_UARTS = {"nxp-16550": _nxp_16550, "stm32-usart": _stm32_usart}


def uart_baud(board: BoardSpec, baud: int) -> int:
    """The bit rate (integer baud, as the firmware computes it) nearest ``baud`` on ``board``."""
    try:
        rate = _UARTS[board.uart]
    except KeyError:
        raise BuildError(f"{board.name}: target.json uart {board.uart!r} is not one of {', '.join(_UARTS)}") from None
    return rate(board.uart_clock_hz, int(baud))


def check_uart_baud(board: BoardSpec, baud: int) -> int:
    """:func:`uart_baud`, refused with a :class:`BuildError` beyond :data:`MAX_BAUD_ERROR`."""
    rate = uart_baud(board, baud)
    error = rate / baud - 1.0
    if abs(error) > MAX_BAUD_ERROR:
        raise BuildError(f"mavlink.baud: {baud} baud on {board.name} ({board.uart} from "
                         f"{board.uart_clock_hz / 1e6:g} MHz): nearest {rate} baud ({100 * error:+.1f} %), more "
                         f"than {100 * MAX_BAUD_ERROR:g} % off; choose a rate its divider makes (e.g. 921600)")
    return rate
