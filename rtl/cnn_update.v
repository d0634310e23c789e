// cnn_update -- round/saturate stage of a PE: the accumulator becomes the new state words.
//
// Combinational (the PE registers its outputs). docs/microarch.md "What a step computes":
//   a = fit(acc -> acc_bits, AMODE)                                    (event 1)
//   second order: w' = cast(a -> velocity), u' = fit(u + cast(s -> state)), s = w' (symplectic,
//                 KIND 0) or the old w (forward Euler, KIND 1)           (events 2, 3)
//   first order:  x' = cast(a -> state), clipped to [-1, 1] for FSR (KIND 3); w kept (event 2)
// ev = number of casts that saturated or wrapped (0..3), as cnn_array/models/fixed.py counts.
// EF = 1 (noise_shaping: error_feedback, second order): the accumulator gets the remainder ew of
// the previous velocity cast before the fit, s gets the remainder eu of the previous w -> u cast,
// and each cast's new remainder (0 after a saturated or wrapped cast, or when it drops no bits)
// goes out as ew_new / eu_new (fixedpoint.kernels.ef_remainder).
// DITHER = 1 (noise_shaping: dither, second order): a pseudo-random offset, uniform over one LSB
// of the cast's output, is added before each cast: fx_dither(step, dix (+ 1), bits dropped), the
// counter-based generator of fixedpoint.kernels.dither_offset (splitmix64 finaliser).
`default_nettype none

module cnn_update #(
    parameter integer KIND  = 0,   // 0 symplectic_euler, 1 forward_euler, 2 chua_yang, 3 fsr
    parameter integer SB    = 18,  // state word bits / fractional bits
    parameter integer SF    = 14,
    parameter integer VB    = 18,  // velocity (w) word bits / fractional bits
    parameter integer VF    = 22,
    parameter integer AB    = 48,  // accumulator word bits
    parameter integer AF    = 38,  // accumulator fractional bits
    parameter integer RMODE = 6,
    parameter integer OMODE = 0,
    parameter integer AMODE = 0,
    parameter integer EF    = 0,   // error-feedback rounding
    parameter integer DITHER = 0,  // seeded dithered rounding
    parameter integer SEED  = 0    // the dither's seed (0 .. 2^31 - 1)
) (
    input  wire [63:0]          step,   // the step being computed
    input  wire [63:0]          dix,    // 2 (layer N + cell)
    input  wire signed [63:0]   acc,
    input  wire signed [SB-1:0] u_old,
    input  wire signed [VB-1:0] w_old,
    input  wire signed [63:0]   ew_old,
    input  wire signed [63:0]   eu_old,
    output reg  signed [SB-1:0] u_new,
    output reg  signed [VB-1:0] w_new,
    output reg  signed [63:0]   ew_new,
    output reg  signed [63:0]   eu_new,
    output reg  [1:0]           ev
);
    /* verilator no_inline_module */  // keep its functions in its own scope when PEs share a module
    `include "cnn_fixed.vh"

    localparam integer SECOND = (KIND < 2) ? 1 : 0;
    localparam integer D_ACC = AF - ((SECOND != 0) ? VF : SF);   // bits dropped by the accumulator cast
    localparam integer D_W = VF - SF;                     // bits dropped from w to u

    function [63:0] zext32;                     // a 32-bit integer, zero-extended
        input integer v;
        begin
            zext32 = 64'd0;
            zext32[31:0] = v;
        end
    endfunction
    localparam [63:0] SEED64 = zext32(SEED);

    function signed [63:0] fx_dither;           // uniform in [-2^(d-1), 2^(d-1)); 0 for d <= 0
        input [63:0] k;
        input [63:0] index;
        input integer d;
        reg [63:0] z;
        begin
            z = k * 64'h9E3779B97F4A7C15 + (SEED64 << 32) + index;
            z = (z ^ (z >> 30)) * 64'hBF58476D1CE4E5B9;
            z = (z ^ (z >> 27)) * 64'h94D049BB133111EB;
            z = z ^ (z >> 31);
            fx_dither = (d > 0) ? $signed(z >> (64 - d)) - (64'sd1 <<< (d - 1)) : 64'sd0;
        end
    endfunction

    reg [65:0] a_r, c_r, d_r, u_r;
    reg signed [63:0] step_w, sum, one, x;

    always @* begin
        a_r = fx_fit(((EF != 0 && SECOND != 0) ? acc + ew_old : acc)
                     + ((DITHER != 0 && SECOND != 0) ? fx_dither(step, dix, D_ACC) : 64'sd0), AB, AMODE);
        ew_new = 64'sd0;
        eu_new = 64'sd0;
        c_r = 66'd0;
        d_r = 66'd0;
        u_r = 66'd0;
        step_w = 64'sd0;
        sum = 64'sd0;
        one = 64'sd1 <<< SF;
        x = 64'sd0;
        u_new = u_old;
        w_new = w_old;
        if (SECOND != 0) begin
            c_r = fx_cast(a_r[63:0], D_ACC, VB, RMODE, OMODE);
            w_new = c_r[VB-1:0];
            step_w = (KIND == 0) ? c_r[63:0] : {{(64-VB){w_old[VB-1]}}, w_old};
            if (EF != 0) begin
                if (D_ACC > 0 && c_r[65:64] == 2'd0)
                    ew_new = a_r[63:0] - (c_r[63:0] <<< D_ACC);
                step_w = step_w + eu_old;
            end
            if (DITHER != 0)
                step_w = step_w + fx_dither(step, dix + 64'd1, D_W);
            d_r = fx_cast(step_w, D_W, SB, RMODE, OMODE);
            if (EF != 0 && D_W > 0 && d_r[65:64] == 2'd0)
                eu_new = step_w - (d_r[63:0] <<< D_W);
            sum = {{(64-SB){u_old[SB-1]}}, u_old} + d_r[63:0];
            u_r = fx_fit(sum, SB, OMODE);
            u_new = u_r[SB-1:0];
            ev = {1'b0, a_r[65:64] != 2'd0} + {1'b0, c_r[65:64] != 2'd0}
                 + {1'b0, (u_r[65:64] != 2'd0) || (d_r[65:64] != 2'd0)};
        end else begin
            c_r = fx_cast(a_r[63:0], D_ACC, SB, RMODE, OMODE);
            x = c_r[63:0];
            if (KIND == 3)
                x = (x > one) ? one : ((x < -one) ? -one : x);
            u_new = x[SB-1:0];
            ev = {1'b0, a_r[65:64] != 2'd0} + {1'b0, c_r[65:64] != 2'd0};
        end
    end
    wire unused = &{1'b0, u_r[63:SB], step, dix, 1'b0};
endmodule

`default_nettype wire
