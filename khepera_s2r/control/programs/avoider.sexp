; A hand-written obstacle avoider, the baseline of `evolve --task avoid`: straight ahead, and turn
; right in place while something is ahead. (Turning away from side obstacles as well makes it
; explore less: with the default perceptrons it then turns most of the time.)
(IOF TR MF)
