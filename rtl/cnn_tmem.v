// cnn_tmem -- template memories of the chip: synchronous-read ROMs a synthesizer maps to block RAM.
//
// Lane ROMs (docs/rtl.md, "Memories"): PE k's lane g owns the file `tm_p<kk>_l<gg>.hex`, written
// by cnn_array/rtl_verify.py from the `cnnchip export` images (coef.hex, self_coef.hex,
// input_coef.hex): word (local cell * L + layer) * NG + group is the coefficient of tap
// group * G + g of the layer's tap list (tp_l<gg>.hex) for that cell, 0 past the list. Each lane so
// holds only its own stripe's cells and its own taps: a step reads one word per lane per cycle
// and no word is stored twice. Space-invariant programs without input taps keep one cell (the
// PE loads its coefficient registers from it). The other images are the export's own:
//   bias.hex        cell * BIAS_LS + layer               (AB bits)
//   fixed.hex       cell                                 (1 bit)
//   nbr.hex         cell * 9 + slot, -1 = no tap         (NBW bits; only a validity mask here)
// A memory the export left out (HAS_* = 0, all words zero) is not instantiated and reads 0.
// Every read port is synchronous: the word of the address presented in one cycle is on the
// output in the next.
`default_nettype none

module cnn_tmem (
    clk,
    ln_addr,
    ln_data,
    b_cell,
    b_p,
    b_data,
    f_cell,
    f_data,
    nb_cell,
    nb_slot,
    nb_present
);
    parameter integer ROWS = 4;         // grid rows
    parameter integer COLS = 5;         // grid columns
    parameter integer L = 2;            // layers
    parameter integer P = 2;            // PEs
    parameter integer G = 3;            // coefficient lanes per PE
    parameter integer TMAX = 14;        // taps per layer, padded
    parameter integer TAW = 8;          // lane ROM address bits
    parameter integer TCL = 1;          // lane ROMs hold every cell of the stripe (else one)
    parameter integer CB = 18;          // coef word bits
    parameter integer AB = 48;          // bias (accumulator) word bits
    parameter integer BIAS_LS = 1;      // bias layers stored
    parameter integer NBW = 6;          // nbr word bits
    parameter integer HAS_LANE = 1;     // any coefficient memory (coef, self_coef, input_coef)
    parameter integer HAS_BIAS = 0;
    parameter integer HAS_FIXED = 1;
    parameter integer HAS_NBR = 0;
    parameter BIAS_FILE = "bias.hex";
    parameter FIXED_FILE = "fixed.hex";
    parameter NBR_FILE = "nbr.hex";

    `include "cnn_fixed.vh"

    localparam integer N = ROWS * COLS;
    localparam integer CWB = cnn_abits(N);
    localparam integer LWB = cnn_abits(L);
    localparam integer NG = (TMAX + G - 1) / G;

    input wire clk;
    input wire [P*TAW-1:0] ln_addr;     // one lane-ROM address per PE (all its lanes)
    output wire [P*G*CB-1:0] ln_data;
    input wire [P*CWB-1:0] b_cell;
    input wire [P*LWB-1:0] b_p;
    output wire [P*AB-1:0] b_data;
    input wire [P*CWB-1:0] f_cell;
    output wire [P-1:0] f_data;
    input wire [P*G*CWB-1:0] nb_cell;
    input wire [P*G*4-1:0] nb_slot;
    output wire [P*G-1:0] nb_present;

    genvar k, l;
    generate
        for (k = 0; k < P; k = k + 1) begin : g_pe
            localparam integer SW = ((k + 1) * COLS) / P - (k * COLS) / P;
            localparam integer DEPTH = ((TCL != 0) ? ROWS * SW : 1) * L * NG;
            localparam [7:0] K1 = 48 + k / 10, K0 = 48 + k % 10;
            wire [31:0] la = {{(32-TAW){1'b0}}, ln_addr[k*TAW +: TAW]};
            wire unused_la = &{1'b0, la, 1'b0};
            for (l = 0; l < G; l = l + 1) begin : g_lane
                localparam [7:0] G1 = 48 + l / 10, G0 = 48 + l % 10;
                localparam [8*14-1:0] LANE_FILE = {"tm_p", K1, K0, "_l", G1, G0, ".hex"};
                if (HAS_LANE != 0) begin : g_rom
                    reg [CB-1:0] mem [0:DEPTH-1];
                    reg [CB-1:0] rd;
                    initial $readmemh(LANE_FILE, mem);
                    always @(posedge clk)
                        rd <= mem[la];
                    assign ln_data[(k*G+l)*CB +: CB] = rd;
                end else begin : g_norom
                    assign ln_data[(k*G+l)*CB +: CB] = {CB{1'b0}};
                end

                wire [31:0] nbc = {{(32-CWB){1'b0}}, nb_cell[(k*G+l)*CWB +: CWB]};
                wire [31:0] nbs = {28'd0, nb_slot[(k*G+l)*4 +: 4]};
                if (HAS_NBR != 0) begin : g_nbr
                    reg [NBW-1:0] mem [0:N*9-1];
                    reg [NBW-1:0] word;
                    initial $readmemh(NBR_FILE, mem);
                    always @(posedge clk)
                        word <= mem[cnn_cmul(nbc, 9) + nbs];
                    assign nb_present[k*G+l] = ~word[NBW-1];
                    wire unused = &{1'b0, word, 1'b0};
                end else begin : g_nonbr
                    wire unused = &{1'b0, nbc, nbs, 1'b0};
                    assign nb_present[k*G+l] = 1'b1;
                end
            end

            wire [31:0] bc = {{(32-CWB){1'b0}}, b_cell[k*CWB +: CWB]};
            wire [31:0] bp = {{(32-LWB){1'b0}}, b_p[k*LWB +: LWB]};
            if (HAS_BIAS != 0) begin : g_bias
                reg [AB-1:0] mem [0:N*BIAS_LS-1];
                reg [AB-1:0] rd;
                initial $readmemh(BIAS_FILE, mem);
                always @(posedge clk)
                    rd <= mem[cnn_cmul(bc, BIAS_LS) + ((BIAS_LS > 1) ? bp : 32'd0)];
                assign b_data[k*AB +: AB] = rd;
            end else begin : g_nobias
                wire unused = &{1'b0, bc, bp, 1'b0};
                assign b_data[k*AB +: AB] = {AB{1'b0}};
            end
            if (HAS_FIXED != 0) begin : g_fixed
                reg mem [0:N-1];
                reg rd;
                initial $readmemh(FIXED_FILE, mem);
                always @(posedge clk)
                    rd <= mem[f_cell[k*CWB +: CWB]];
                assign f_data[k] = rd;
            end else begin : g_nofixed
                wire unused = &{1'b0, f_cell[k*CWB +: CWB], 1'b0};
                assign f_data[k] = 1'b0;
            end
        end
    endgenerate
endmodule

`default_nettype wire
