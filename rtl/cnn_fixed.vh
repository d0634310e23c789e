// cnn_fixed.vh -- fixed-point word functions shared by the cnnchip RTL (included inside modules).
//
// The same arithmetic as fixedpoint/kernels.py (fit_word, round_shift, cast_word): one rounding
// and one overflow decision per cast, every overflow reported as an event. Words travel as
// 64-bit two's complement values; results are {event[1:0], word[63:0]} with event 0 none,
// 1 saturated, 2 wrapped. Mode codes are those of fixedpoint/modes.py:
//   rounding 0 floor, 1 toward_zero, 2 half_up, 3 half_down, 4 half_zero, 5 half_away, 6 half_even
//   overflow 0 saturate, 1 wrap, 2 saturate_sym

// ceil(log2(v)) for v >= 1 (0 for v = 1)
function integer cnn_clog2;
    input integer v;
    integer t;
    begin
        cnn_clog2 = 0;
        for (t = v - 1; t > 0; t = t >> 1)
            cnn_clog2 = cnn_clog2 + 1;
    end
endfunction

// at least one bit to address v entries
function integer cnn_abits;
    input integer v;
    begin
        cnn_abits = (v > 1) ? cnn_clog2(v) : 1;
    end
endfunction

// x * c for a constant c (0 <= c < 2^31) as shifts and adds: address arithmetic by constants
// stays in the logic and never takes a hardware multiplier
function [31:0] cnn_cmul;
    input [31:0] x;
    input integer c;
    integer i;
    begin
        cnn_cmul = 32'd0;
        for (i = 0; i < 31; i = i + 1)
            if (((c >> i) & 1) != 0)
                cnn_cmul = cnn_cmul + (x << i);
    end
endfunction

function integer cnn_max;
    input integer a;
    input integer b;
    begin
        cnn_max = (a > b) ? a : b;
    end
endfunction

// low `bits` bits of v, sign-extended (two's complement wrap into a bits-wide word)
function signed [63:0] fx_wrapbits;
    input signed [63:0] v;
    input integer bits;
    reg signed [63:0] m;
    begin
        if (bits >= 64) begin
            fx_wrapbits = v;
        end else begin
            m = v <<< (64 - bits);
            fx_wrapbits = m >>> (64 - bits);
        end
    end
endfunction

// fit v into a signed bits-wide word with overflow mode omode
function [65:0] fx_fit;
    input signed [63:0] v;
    input integer bits;
    input integer omode;
    reg signed [63:0] hi;
    reg signed [63:0] lo;
    begin
        if (bits >= 64) begin
            fx_fit = {2'd0, v};
        end else begin
            hi = (64'sd1 <<< (bits - 1)) - 64'sd1;
            lo = (omode == 2) ? -hi : -hi - 64'sd1;
            if (v > hi || v < lo) begin
                if (omode == 1)
                    fx_fit = {2'd2, fx_wrapbits(v, bits)};
                else
                    fx_fit = {2'd1, (v > hi) ? hi : lo};
            end else begin
                fx_fit = {2'd0, v};
            end
        end
    end
endfunction

// raw / 2**d rounded with mode rmode, 1 <= d <= 62 (exact: the remainder is kept whole)
function signed [63:0] fx_rshift;
    input signed [63:0] raw;
    input integer d;
    input integer rmode;
    reg signed [63:0] q;
    reg [63:0] r;
    reg [63:0] half;
    reg neg;
    reg inc;
    begin
        q = raw >>> d;
        r = raw & ((64'd1 << d) - 64'd1);
        half = 64'd1 << (d - 1);
        neg = raw[63];
        case (rmode)
            0: inc = 1'b0;
            1: inc = (r != 64'd0) && neg;
            2: inc = (r >= half);
            3: inc = (r > half);
            4: inc = (r > half) || ((r == half) && neg);
            5: inc = (r > half) || ((r == half) && !neg);
            default: inc = (r > half) || ((r == half) && q[0]);
        endcase
        fx_rshift = q + $signed({63'd0, inc});
    end
endfunction

// drop d fractional bits of raw (d > 0: round with rmode; d <= 0: exact left shift by -d <= 62),
// then fit into a signed bits-wide word with omode
function [65:0] fx_cast;
    input signed [63:0] raw;
    input integer d;
    input integer bits;
    input integer rmode;
    input integer omode;
    reg signed [127:0] x;
    reg signed [127:0] hi;
    reg signed [127:0] lo;
    begin
        if (d > 0) begin
            fx_cast = fx_fit(fx_rshift(raw, d, rmode), bits, omode);
        end else if (d == 0) begin
            fx_cast = fx_fit(raw, bits, omode);
        end else begin
            x = $signed({{64{raw[63]}}, raw});
            x = x <<< (-d);
            hi = (128'sd1 <<< (bits - 1)) - 128'sd1;
            lo = (omode == 2) ? -hi : -hi - 128'sd1;
            if (x > hi || x < lo) begin
                if (omode == 1)
                    fx_cast = {2'd2, fx_wrapbits(x[63:0], bits)};
                else
                    fx_cast = {2'd1, (x > hi) ? hi[63:0] : lo[63:0]};
            end else begin
                fx_cast = {2'd0, x[63:0]};
            end
        end
    end
endfunction
