; A hand-written obstacle avoider, the baseline of `evolve --task avoid`: straight ahead until
; something is near, then turn away from it (left when it is ahead on both sides).
(IOF (IOL TR TL)
     (IOL TR
          (IOR TL MF)))
